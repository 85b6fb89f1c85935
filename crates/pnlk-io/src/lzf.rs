//! LZF, the codec of PCD's `binary_compressed`: a checked decoder and a simple encoder.

/// Decompresses `input`, which must expand to exactly `expected` bytes.
pub fn decompress(input: &[u8], expected: usize) -> Result<Vec<u8>, String> {
    // Never trust the declared size for the allocation; grow as data arrives.
    let mut out: Vec<u8> =
        Vec::with_capacity(expected.min(input.len().saturating_mul(8)).min(1 << 26));
    let mut i = 0;
    while i < input.len() {
        let ctrl = input[i] as usize;
        i += 1;
        if ctrl < 32 {
            let n = ctrl + 1;
            if i + n > input.len() {
                return Err(format!(
                    "a literal run at compressed byte {} overruns the input",
                    i - 1
                ));
            }
            if out.len() + n > expected {
                return Err("the data expands past its declared size".into());
            }
            out.extend_from_slice(&input[i..i + n]);
            i += n;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                let Some(&b) = input.get(i) else {
                    return Err("the input ends inside a back-reference".into());
                };
                len += b as usize;
                i += 1;
            }
            len += 2;
            let Some(&b) = input.get(i) else {
                return Err("the input ends inside a back-reference".into());
            };
            i += 1;
            let offset = ((ctrl & 0x1f) << 8) + b as usize + 1;
            if offset > out.len() {
                return Err(format!(
                    "a back-reference at compressed byte {} points before the start",
                    i - 2
                ));
            }
            if out.len() + len > expected {
                return Err("the data expands past its declared size".into());
            }
            let start = out.len() - offset;
            for k in 0..len {
                let v = out[start + k];
                out.push(v);
            }
        }
    }
    if out.len() != expected {
        return Err(format!(
            "the data expands to {} bytes, the header says {expected}",
            out.len()
        ));
    }
    Ok(out)
}

/// A simple LZF compressor (literal runs and greedy back-references), used by the PCD writer
/// in tests and to check the decoder.
pub fn compress(input: &[u8]) -> Vec<u8> {
    use std::collections::HashMap;
    let mut out = Vec::new();
    let mut lit: Vec<u8> = Vec::new();
    let mut table: HashMap<[u8; 3], usize> = HashMap::new();
    let flush = |lit: &mut Vec<u8>, out: &mut Vec<u8>| {
        for chunk in lit.chunks(32) {
            out.push((chunk.len() - 1) as u8);
            out.extend_from_slice(chunk);
        }
        lit.clear();
    };
    let mut i = 0;
    while i < input.len() {
        let mut matched = false;
        if i + 3 <= input.len() {
            let key = [input[i], input[i + 1], input[i + 2]];
            if let Some(&j) = table.get(&key) {
                let off = i - j - 1;
                if off < 8192 {
                    let max = (input.len() - i).min(264);
                    let mut len = 0;
                    while len < max && input[j + len] == input[i + len] {
                        len += 1;
                    }
                    if len >= 3 {
                        flush(&mut lit, &mut out);
                        let l = len - 2;
                        if l < 7 {
                            out.push(((l << 5) | (off >> 8)) as u8);
                        } else {
                            out.push(((7 << 5) | (off >> 8)) as u8);
                            out.push((l - 7) as u8);
                        }
                        out.push((off & 0xff) as u8);
                        for k in 0..len {
                            if i + k + 3 <= input.len() {
                                table.insert(
                                    [input[i + k], input[i + k + 1], input[i + k + 2]],
                                    i + k,
                                );
                            }
                        }
                        i += len;
                        matched = true;
                    }
                }
            }
            if !matched {
                table.insert(key, i);
            }
        }
        if !matched {
            lit.push(input[i]);
            i += 1;
        }
    }
    flush(&mut lit, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() {
        let data: Vec<u8> = (0..5000u32)
            .flat_map(|i| ((i % 97) as f32).to_le_bytes())
            .collect();
        let c = compress(&data);
        assert!(c.len() < data.len() / 2);
        assert_eq!(decompress(&c, data.len()).unwrap(), data);
        assert!(decompress(&c, data.len() + 1).is_err());
        assert!(decompress(&c[..c.len() - 1], data.len()).is_err());
        assert!(
            decompress(&[0x20, 0x00], 3).is_err(),
            "reference before start"
        );
    }
}
