//! PyTorch checkpoints, in both of `torch.save`'s containers:
//! - the zip archive (PyTorch ≥ 1.6, most `.pth` files today): `<name>/data.pkl` (the object)
//!   and one raw little-endian entry `<name>/data/<key>` per storage, stored uncompressed;
//! - the legacy file (before 1.6): a sequence of pickles (magic number, protocol version,
//!   system info, the object, the storage keys) followed by the raw storages.
//!
//! The zip container is read with the `zip` crate (stored entries only, as `torch.save` writes
//! them); the pickles with a small interpreter that only builds data: it knows the handful of globals a
//! state dict uses (`collections.OrderedDict`, `torch._utils._rebuild_tensor_v2`,
//! `torch._utils._rebuild_parameter`, `torch.*Storage`) and never executes anything. The storage
//! location tag (`cuda:0`) is ignored.

use super::{CheckpointError, Tensor};
use std::collections::{BTreeMap, HashMap};

const MAGIC: u128 = 0x1950a86a20f9469cfc6c;

/// Whether bytes start like a legacy PyTorch file (a protocol-2 pickle of the magic number).
pub fn is_legacy(bytes: &[u8]) -> bool {
    bytes.starts_with(b"\x80\x02\x8a\x0a\x6c\xfc\x9c\x46\xf9\x20\x6a\xa8\x50\x19")
}

#[derive(Debug, Clone)]
enum Obj {
    None,
    Bool(bool),
    Int(i64),
    Float,
    Str(String),
    Bytes,
    Tuple(Vec<usize>),
    List(Vec<usize>),
    Dict(Vec<(usize, usize)>),
    Global(String),
    /// A storage: (key, element type).
    Storage(String, String),
    /// A tensor view of a storage.
    TensorRef {
        storage: usize,
        offset: usize,
        size: Vec<usize>,
        stride: Vec<usize>,
    },
    /// Any other call, kept opaque.
    Opaque,
    Mark,
}

fn err(at: usize, m: impl Into<String>) -> CheckpointError {
    CheckpointError::Format(format!("PyTorch pickle, byte {at}: {}", m.into()))
}

struct Vm<'a> {
    b: &'a [u8],
    pos: usize,
    heap: Vec<Obj>,
    stack: Vec<usize>,
    memo: HashMap<u32, usize>,
}

impl<'a> Vm<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], CheckpointError> {
        if self.b.len() - self.pos < n {
            return Err(err(self.pos, "unexpected end of file"));
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, CheckpointError> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> Result<u16, CheckpointError> {
        let s = self.take(2)?;
        Ok(u16::from_le_bytes([s[0], s[1]]))
    }
    fn u32(&mut self) -> Result<u32, CheckpointError> {
        let s = self.take(4)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    fn line(&mut self) -> Result<String, CheckpointError> {
        let rest = &self.b[self.pos..];
        let n = rest
            .iter()
            .position(|&c| c == b'\n')
            .ok_or_else(|| err(self.pos, "unterminated line"))?;
        let s = String::from_utf8_lossy(&rest[..n]).into_owned();
        self.pos += n + 1;
        Ok(s)
    }
    fn push(&mut self, o: Obj) {
        self.heap.push(o);
        self.stack.push(self.heap.len() - 1);
    }
    fn pop(&mut self) -> Result<usize, CheckpointError> {
        self.stack
            .pop()
            .ok_or_else(|| err(self.pos, "stack underflow"))
    }
    fn pop_mark(&mut self) -> Result<Vec<usize>, CheckpointError> {
        let m = self
            .stack
            .iter()
            .rposition(|&i| matches!(self.heap[i], Obj::Mark))
            .ok_or_else(|| err(self.pos, "no mark on the stack"))?;
        let items = self.stack.split_off(m + 1);
        self.stack.pop();
        Ok(items)
    }
    fn int(&self, i: usize) -> Option<i64> {
        match self.heap[i] {
            Obj::Int(v) => Some(v),
            Obj::Bool(b) => Some(b as i64),
            _ => None,
        }
    }
    fn ints(&self, i: usize) -> Option<Vec<usize>> {
        match &self.heap[i] {
            Obj::Tuple(v) | Obj::List(v) => v
                .iter()
                .map(|&j| self.int(j).and_then(|x| usize::try_from(x).ok()))
                .collect(),
            _ => None,
        }
    }
    fn str(&self, i: usize) -> Option<&str> {
        match &self.heap[i] {
            Obj::Str(s) => Some(s),
            _ => None,
        }
    }

    /// Runs one pickle to its STOP and returns the result.
    fn run(&mut self) -> Result<usize, CheckpointError> {
        self.stack.clear();
        self.memo.clear();
        loop {
            let at = self.pos;
            let op = self.u8()?;
            match op {
                0x80 => {
                    self.u8()?;
                } // PROTO
                0x95 => {
                    self.take(8)?;
                } // FRAME
                b'.' => return self.pop(),
                b'(' => self.push(Obj::Mark),
                b')' => self.push(Obj::Tuple(vec![])),
                b']' => self.push(Obj::List(vec![])),
                b'}' => self.push(Obj::Dict(vec![])),
                b'N' => self.push(Obj::None),
                0x88 => self.push(Obj::Bool(true)),
                0x89 => self.push(Obj::Bool(false)),
                b'K' => {
                    let v = self.u8()? as i64;
                    self.push(Obj::Int(v))
                }
                b'M' => {
                    let v = self.u16()? as i64;
                    self.push(Obj::Int(v))
                }
                b'J' => {
                    let v = self.u32()? as i32 as i64;
                    self.push(Obj::Int(v))
                }
                0x8a => {
                    // LONG1: little-endian two's complement of n bytes.
                    let n = self.u8()? as usize;
                    let s = self.take(n)?;
                    let mut v: i128 = 0;
                    for (k, &byte) in s.iter().enumerate().take(16) {
                        v |= (byte as i128) << (8 * k);
                    }
                    if n > 0 && n < 16 && s[n - 1] & 0x80 != 0 {
                        v -= 1i128 << (8 * n);
                    }
                    let o = if v == MAGIC as i128 {
                        Obj::Int(-1)
                    } else {
                        Obj::Int(v.clamp(i64::MIN as i128, i64::MAX as i128) as i64)
                    };
                    self.push(o)
                }
                b'G' => {
                    self.take(8)?;
                    self.push(Obj::Float)
                }
                b'X' => {
                    let n = self.u32()? as usize;
                    let s = String::from_utf8_lossy(self.take(n)?).into_owned();
                    self.push(Obj::Str(s))
                }
                0x8c => {
                    let n = self.u8()? as usize;
                    let s = String::from_utf8_lossy(self.take(n)?).into_owned();
                    self.push(Obj::Str(s))
                }
                b'U' | b'C' => {
                    let n = self.u8()? as usize;
                    self.take(n)?;
                    self.push(Obj::Bytes)
                }
                b'T' | b'B' => {
                    let n = self.u32()? as usize;
                    self.take(n)?;
                    self.push(Obj::Bytes)
                }
                b'q' => {
                    let k = self.u8()? as u32;
                    let top = *self
                        .stack
                        .last()
                        .ok_or_else(|| err(at, "memo of an empty stack"))?;
                    self.memo.insert(k, top);
                }
                b'r' => {
                    let k = self.u32()?;
                    let top = *self
                        .stack
                        .last()
                        .ok_or_else(|| err(at, "memo of an empty stack"))?;
                    self.memo.insert(k, top);
                }
                0x94 => {
                    let k = self.memo.len() as u32;
                    let top = *self
                        .stack
                        .last()
                        .ok_or_else(|| err(at, "memo of an empty stack"))?;
                    self.memo.insert(k, top);
                }
                b'h' | b'j' => {
                    let k = if op == b'h' {
                        self.u8()? as u32
                    } else {
                        self.u32()?
                    };
                    let i = *self
                        .memo
                        .get(&k)
                        .ok_or_else(|| err(at, format!("unknown memo key {k}")))?;
                    self.stack.push(i);
                }
                b't' => {
                    let items = self.pop_mark()?;
                    self.push(Obj::Tuple(items))
                }
                0x85..=0x87 => {
                    let n = (op - 0x84) as usize;
                    if self.stack.len() < n {
                        return Err(err(at, "stack underflow"));
                    }
                    let items = self.stack.split_off(self.stack.len() - n);
                    self.push(Obj::Tuple(items))
                }
                b'a' => {
                    let v = self.pop()?;
                    let l = *self
                        .stack
                        .last()
                        .ok_or_else(|| err(at, "append to nothing"))?;
                    if let Obj::List(items) = &mut self.heap[l] {
                        items.push(v)
                    }
                }
                b'e' => {
                    let vs = self.pop_mark()?;
                    let l = *self
                        .stack
                        .last()
                        .ok_or_else(|| err(at, "append to nothing"))?;
                    if let Obj::List(items) = &mut self.heap[l] {
                        items.extend(vs)
                    }
                }
                b's' | b'u' => {
                    let kv = if op == b's' {
                        let v = self.pop()?;
                        let k = self.pop()?;
                        vec![k, v]
                    } else {
                        self.pop_mark()?
                    };
                    if kv.len() % 2 != 0 {
                        return Err(err(at, "odd number of dict items"));
                    }
                    let d = *self
                        .stack
                        .last()
                        .ok_or_else(|| err(at, "set item of nothing"))?;
                    if let Obj::Dict(items) = &mut self.heap[d] {
                        items.extend(kv.chunks_exact(2).map(|c| (c[0], c[1])));
                    }
                }
                b'c' => {
                    let m = self.line()?;
                    let n = self.line()?;
                    self.push(Obj::Global(format!("{m}.{n}")))
                }
                0x93 => {
                    let n = self.pop()?;
                    let m = self.pop()?;
                    let g = format!(
                        "{}.{}",
                        self.str(m).unwrap_or(""),
                        self.str(n).unwrap_or("")
                    );
                    self.push(Obj::Global(g))
                }
                b'Q' => {
                    // BINPERSID: ('storage', StorageType, key, location, size, view)
                    let pid = self.pop()?;
                    let o = match &self.heap[pid] {
                        Obj::Tuple(t) if t.len() >= 3 && self.str(t[0]) == Some("storage") => {
                            let ty = match &self.heap[t[1]] {
                                Obj::Global(g) => g.clone(),
                                _ => String::new(),
                            };
                            Obj::Storage(self.str(t[2]).unwrap_or("").to_string(), ty)
                        }
                        _ => return Err(err(at, "an unknown persistent id")),
                    };
                    self.push(o)
                }
                b'R' | 0x81 => {
                    let args = self.pop()?;
                    let f = self.pop()?;
                    let name = match &self.heap[f] {
                        Obj::Global(g) => g.clone(),
                        _ => String::new(),
                    };
                    let a = match &self.heap[args] {
                        Obj::Tuple(a) => a.clone(),
                        _ => vec![],
                    };
                    let o = match name.as_str() {
                        "collections.OrderedDict" => Obj::Dict(vec![]),
                        "torch._utils._rebuild_tensor_v2" | "torch._utils._rebuild_tensor"
                            if a.len() >= 4 =>
                        {
                            let storage = a[0];
                            let offset = self.int(a[1]).and_then(|x| usize::try_from(x).ok());
                            match (offset, self.ints(a[2]), self.ints(a[3])) {
                                (Some(offset), Some(size), Some(stride)) => Obj::TensorRef {
                                    storage,
                                    offset,
                                    size,
                                    stride,
                                },
                                _ => {
                                    return Err(err(
                                        at,
                                        "a tensor with a bad offset, size or stride",
                                    ));
                                }
                            }
                        }
                        "torch._utils._rebuild_parameter" if !a.is_empty() => {
                            self.heap[a[0]].clone()
                        }
                        _ => Obj::Opaque,
                    };
                    self.push(o)
                }
                b'b' => {
                    // BUILD: state is applied to dicts only; other objects stay opaque.
                    let state = self.pop()?;
                    let o = *self
                        .stack
                        .last()
                        .ok_or_else(|| err(at, "build of nothing"))?;
                    if let (Obj::Dict(_), Obj::Dict(s)) = (&self.heap[o], &self.heap[state]) {
                        let s = s.clone();
                        if let Obj::Dict(items) = &mut self.heap[o] {
                            items.extend(s);
                        }
                    }
                }
                b'0' => {
                    self.pop()?;
                }
                b'2' => {
                    let top = *self.stack.last().ok_or_else(|| err(at, "dup of nothing"))?;
                    self.stack.push(top);
                }
                other => return Err(err(at, format!("unsupported pickle opcode 0x{other:02x}"))),
            }
        }
    }
}

fn elem_size(storage_type: &str) -> Option<(usize, &'static str)> {
    Some(match storage_type.rsplit('.').next()? {
        "FloatStorage" => (4, "F32"),
        "DoubleStorage" => (8, "F64"),
        "HalfStorage" => (2, "F16"),
        "BFloat16Storage" => (2, "BF16"),
        "LongStorage" => (8, "I64"),
        "IntStorage" => (4, "I32"),
        _ => return None,
    })
}

/// Whether bytes start like a zip archive (what `torch.save` writes since PyTorch 1.6).
pub fn is_zip(bytes: &[u8]) -> bool {
    bytes.starts_with(b"PK\x03\x04")
}

fn zip_err(m: impl std::fmt::Display) -> CheckpointError {
    CheckpointError::Format(format!("PyTorch zip checkpoint: {m}"))
}

/// Reads the tensors of a zip-based PyTorch state dict (or of the state dict inside a
/// checkpoint dict such as `{"model": ..., "epoch": ...}`).
pub fn read_zip(bytes: &[u8]) -> Result<BTreeMap<String, Tensor>, CheckpointError> {
    use std::io::Read;
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(bytes)).map_err(zip_err)?;
    let pickle_name = archive
        .file_names()
        .filter_map(Result::ok)
        .find(|n| n == "data.pkl" || n.ends_with("/data.pkl"))
        .map(|n| n.into_owned())
        .ok_or_else(|| zip_err("no data.pkl entry (not a torch.save archive)"))?;
    let prefix = &pickle_name[..pickle_name.len() - "data.pkl".len()];
    let mut entry = |name: &str, limit: u64| -> Result<Vec<u8>, CheckpointError> {
        let f = archive
            .by_name(name)
            .map_err(|e| zip_err(format!("{name}: {e}")))?;
        if f.size() > limit {
            return Err(zip_err(format!(
                "{name}: {} bytes, more than the {limit} expected",
                f.size()
            )));
        }
        let mut out = Vec::with_capacity(f.size() as usize);
        f.take(limit)
            .read_to_end(&mut out)
            .map_err(|e| zip_err(format!("{name}: {e}")))?;
        Ok(out)
    };
    if let Ok(order) = entry(&format!("{prefix}byteorder"), 16)
        && order.trim_ascii() != b"little"
    {
        return Err(zip_err(format!(
            "storages in {:?} byte order (only little-endian is read)",
            String::from_utf8_lossy(&order)
        )));
    }
    let pickle = entry(&pickle_name, bytes.len() as u64)?;
    let mut vm = Vm::new(&pickle);
    let root = vm.run()?;
    let mut storages = HashMap::new();
    for (key, ty) in vm.storage_types() {
        let (size, dtype) = elem_size(&ty)
            .ok_or_else(|| zip_err(format!("storage {key}: unsupported type {ty}")))?;
        let raw = entry(&format!("{prefix}data/{key}"), bytes.len() as u64)?;
        if raw.len() % size != 0 {
            return Err(zip_err(format!(
                "storage {key}: {} bytes is not a whole number of {ty} elements",
                raw.len()
            )));
        }
        let t = Tensor::from_le_bytes(dtype, vec![raw.len() / size], &raw)
            .map_err(|m| zip_err(format!("storage {key}: {m}")))?;
        storages.insert(key, t.data);
    }
    state_dict(&vm, root, &storages)
}

impl<'a> Vm<'a> {
    fn new(b: &'a [u8]) -> Self {
        Vm {
            b,
            pos: 0,
            heap: Vec::new(),
            stack: Vec::new(),
            memo: HashMap::new(),
        }
    }

    /// The storages the object graph refers to: key → element type.
    fn storage_types(&self) -> BTreeMap<String, String> {
        self.heap
            .iter()
            .filter_map(|o| match o {
                Obj::Storage(k, t) => Some((k.clone(), t.clone())),
                _ => None,
            })
            .collect()
    }
}

/// Reads the tensors of a legacy PyTorch state dict (or of the first state dict inside a
/// checkpoint dict such as `{"model": ..., "epoch": ...}`).
pub fn read(bytes: &[u8]) -> Result<BTreeMap<String, Tensor>, CheckpointError> {
    let mut vm = Vm::new(bytes);
    let magic = vm.run()?;
    if vm.int(magic) != Some(-1) {
        return Err(err(0, "not a PyTorch file (bad magic number)"));
    }
    let proto = vm.run()?;
    if vm.int(proto) != Some(1001) {
        return Err(err(vm.pos, "unsupported PyTorch protocol version"));
    }
    let _sys_info = vm.run()?;
    let root = vm.run()?;
    let keys_at = vm.pos;
    let keys = vm.run()?;
    let keys: Vec<String> = match &vm.heap[keys] {
        Obj::List(k) => k
            .iter()
            .map(|&i| vm.str(i).unwrap_or("").to_string())
            .collect(),
        _ => return Err(err(keys_at, "expected the list of storage keys")),
    };
    let types = vm.storage_types();
    let mut storages: HashMap<String, Vec<f32>> = HashMap::new();
    for k in &keys {
        let at = vm.pos;
        let ty = types
            .get(k)
            .ok_or_else(|| err(at, format!("storage {k} is not referenced")))?;
        let (size, dtype) =
            elem_size(ty).ok_or_else(|| err(at, format!("unsupported storage type {ty}")))?;
        let count = u64::from_le_bytes(vm.take(8)?.try_into().unwrap_or([0; 8]));
        let n = usize::try_from(count)
            .ok()
            .and_then(|c| c.checked_mul(size))
            .ok_or_else(|| err(at, "storage size overflows"))?;
        let raw = vm.take(n)?;
        let t = Tensor::from_le_bytes(dtype, vec![count as usize], raw)
            .map_err(|m| err(at, m.to_string()))?;
        storages.insert(k.clone(), t.data);
    }
    state_dict(&vm, root, &storages)
}

/// The tensors of the state dict in the object `root`: the dict (root, or one level down)
/// with the most tensor values, each gathered from its storage by offset, size and stride.
fn state_dict(
    vm: &Vm,
    root: usize,
    storages: &HashMap<String, Vec<f32>>,
) -> Result<BTreeMap<String, Tensor>, CheckpointError> {
    // Find the state dict: the dict (root, or one level down) with the most tensor values.
    let tensor_dict = |d: usize| -> usize {
        match &vm.heap[d] {
            Obj::Dict(items) => items
                .iter()
                .filter(|(_, v)| matches!(vm.heap[*v], Obj::TensorRef { .. }))
                .count(),
            _ => 0,
        }
    };
    let mut best = root;
    if let Obj::Dict(items) = &vm.heap[root] {
        for &(_, v) in items {
            if tensor_dict(v) > tensor_dict(best) {
                best = v;
            }
        }
    }
    let Obj::Dict(items) = &vm.heap[best] else {
        return Err(err(0, "the checkpoint holds no state dict"));
    };
    let mut out = BTreeMap::new();
    for &(k, v) in items {
        let (
            Some(name),
            Obj::TensorRef {
                storage,
                offset,
                size,
                stride,
            },
        ) = (vm.str(k), &vm.heap[v])
        else {
            continue;
        };
        let Obj::Storage(key, _) = &vm.heap[*storage] else {
            continue;
        };
        let data = storages
            .get(key)
            .ok_or_else(|| err(0, format!("tensor {name}: storage {key} is missing")))?;
        let count: usize = size.iter().product();
        let mut vals = Vec::with_capacity(count);
        let mut idx = vec![0usize; size.len()];
        for _ in 0..count {
            let at = offset + idx.iter().zip(stride).map(|(i, s)| i * s).sum::<usize>();
            vals.push(
                *data
                    .get(at)
                    .ok_or_else(|| err(0, format!("tensor {name} reaches past its storage")))?,
            );
            for d in (0..idx.len()).rev() {
                idx[d] += 1;
                if idx[d] < size[d] {
                    break;
                }
                idx[d] = 0;
            }
        }
        out.insert(
            name.to_string(),
            Tensor {
                shape: size.clone(),
                data: vals,
            },
        );
    }
    Ok(out)
}
