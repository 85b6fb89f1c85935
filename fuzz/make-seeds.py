#!/usr/bin/env python3
"""Writes small valid files of every format into seeds/<target>/, to start the fuzz corpora."""
import os, struct

here = os.path.dirname(os.path.abspath(__file__))
P = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.5), (0.25, -1.5, 2.0)]
F = [(0, 1, 2), (0, 2, 3)]

def put(target, name, data):
    d = os.path.join(here, "seeds", target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())

def ply(fmt):
    h = (f"ply\nformat {fmt} 1.0\ncomment seed\nelement vertex 4\nproperty float x\nproperty float y\n"
         "property float z\nproperty float nx\nproperty float ny\nproperty float nz\nelement face 2\n"
         "property list uchar int vertex_indices\nelement range_grid 2\nproperty list uchar int vertex_indices\nend_header\n")
    if fmt == "ascii":
        return h + "".join(f"{x} {y} {z} 0 0 1\n" for x, y, z in P) + "".join(f"3 {a} {b} {c}\n" for a, b, c in F) + "0\n1 3\n"
    e = "<" if fmt == "binary_little_endian" else ">"
    b = h.encode()
    for p in P:
        b += struct.pack(e + "6f", *p, 0, 0, 1)
    for f in F:
        b += struct.pack(e + "B3i", 3, *f)
    b += struct.pack(e + "B", 0) + struct.pack(e + "Bi", 1, 3)
    return b

for fmt in ["ascii", "binary_little_endian", "binary_big_endian"]:
    put("ply", fmt + ".ply", ply(fmt))

def pcd(data, fields="x y z"):
    k = len(fields.split())
    return (f"# .PCD v0.7\nVERSION 0.7\nFIELDS {fields}\nSIZE {' '.join(['4'] * k)}\nTYPE {' '.join(['F'] * k)}\n"
            f"COUNT {' '.join(['1'] * k)}\nWIDTH 4\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 4\nDATA {data}\n")
put("pcd", "ascii.pcd", pcd("ascii") + "".join(f"{x} {y} {z}\n" for x, y, z in P))
put("pcd", "binary.pcd", pcd("binary").encode() + b"".join(struct.pack("<3f", *p) for p in P))
fm = b"".join(struct.pack("<4f", *[p[k] for p in P]) for k in range(3))
lzf = b"".join(bytes([len(fm[i:i + 32]) - 1]) + fm[i:i + 32] for i in range(0, len(fm), 32))
put("pcd", "compressed.pcd", pcd("binary_compressed").encode() + struct.pack("<II", len(lzf), len(fm)) + lzf)

body = "".join(f"{x} {y} {z}\n" for x, y, z in P) + "3 0 1 2\n4 0 1 2 3\n"
put("off", "plain.off", "OFF\n4 2 0\n" + body)
put("off", "glued.off", "OFF4 2 0\n" + body)
put("off", "crlf.off", ("OFF\n# c\n4 2 0\nend_header\n" + body).replace("\n", "\r\n"))
put("off", "noff.off", "NOFF\n4 0 0\n" + "".join(f"{x} {y} {z} 0 0 1\n" for x, y, z in P))

put("obj", "m.obj", "# seed\no m\n" + "".join(f"v {x} {y} {z}\n" for x, y, z in P) + "vn 0 0 1\nf 1//1 2//1 3//1\nf -4 -2 -1\n")

s = "solid s\n"
b = b"\0" * 80 + struct.pack("<I", len(F))
for f in F:
    s += "facet normal 0 0 1\nouter loop\n" + "".join("vertex %g %g %g\n" % P[i] for i in f) + "endloop\nendfacet\n"
    b += struct.pack("<3f", 0, 0, 1) + b"".join(struct.pack("<3f", *P[i]) for i in f) + b"\0\0"
put("stl", "ascii.stl", s + "endsolid s\n")
put("stl", "binary.stl", b)

put("xyz", "a.xyz", "".join(f"{x} {y} {z}\n" for x, y, z in P))
put("xyz", "a.csv", "x,y,z,nx,ny,nz\n" + "".join(f"{x},{y},{z},0,0,1\n" for x, y, z in P))
put("xyz", "a.pts", "4\n" + "".join(f"{x};{y};{z};1\n" for x, y, z in P))

def npy(descr, shape, data, fortran=False):
    h = "{'descr': '%s', 'fortran_order': %s, 'shape': %s, }" % (descr, fortran, shape)
    h += " " * ((64 - (10 + len(h) + 1) % 64) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(h)) + h.encode() + data
put("npy", "f8.npy", npy("<f8", "(4, 3)", b"".join(struct.pack("<3d", *p) for p in P)))
put("npy", "f4be.npy", npy(">f4", "(4, 3)", b"".join(struct.pack(">3f", *p) for p in P)))
put("npy", "fortran.npy", npy("<f4", "(4, 3)", b"".join(struct.pack("<4f", *[p[k] for p in P]) for k in range(3)), True))

I = [[1, 0, 0, 0.5], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
put("transform", "t.txt", "".join(" ".join(map(str, r)) + "\n" for r in I))
put("transform", "t.json", '{"transform": %s, "iterations": 3}' % I)
put("transform", "bare.json", str(I))
put("transform", "rows.csv", "0.1,0.2,0.3,0,0,0\n0,0,0,1,2,3\n")
put("transform", "bun.conf", "camera 0 0 0 0 0 0 1\nbmesh bun000.ply 0 0 0 0 0 0 1\nbmesh bun045.ply -0.05 0 0 0 0.3 0 0.95\n")
put("transform", "t.npy", npy("<f8", "(4, 4)", b"".join(struct.pack("<4d", *r) for r in I)))

# A tiny pnlk-layout safetensors model (3 → 4, with BatchNorm).
import json as _json
tensors = {"layers.0.weight": ([4, 3], [0.1] * 12), "layers.0.bias": ([4], [0.0] * 4)}
for n in ["weight", "bias", "running_mean", "running_var"]:
    tensors["layers.0.bn." + n] = ([4], [1.0] * 4)
header, data = {}, b""
for name, (shape, vals) in sorted(tensors.items()):
    start = len(data)
    data += struct.pack("<%df" % len(vals), *vals)
    header[name] = {"dtype": "F32", "shape": shape, "data_offsets": [start, len(data)]}
h = _json.dumps(header).encode()
h += b" " * ((8 - len(h) % 8) % 8)
put("model", "tiny.safetensors", struct.pack("<Q", len(h)) + h + data)
# The same tensors as a PyTorch >= 1.6 zip checkpoint (torch.save's layout, pickle by hand).
import io as _io, zipfile as _zipfile
def _x(s):
    return b"X" + struct.pack("<I", len(s)) + s.encode()
def _j(v):
    return b"J" + struct.pack("<i", v)
pkl = b"\x80\x02ccollections\nOrderedDict\n)R("
for key, (name, (shape, vals)) in enumerate(sorted(tensors.items())):
    stride = [1] * len(shape)
    for d in range(len(shape) - 2, -1, -1):
        stride[d] = stride[d + 1] * shape[d + 1]
    pkl += _x(name) + b"ctorch._utils\n_rebuild_tensor_v2\n((" + _x("storage")
    pkl += b"ctorch\nFloatStorage\n" + _x(str(key)) + _x("cpu") + _j(len(vals)) + b"tQ" + _j(0)
    pkl += b"(" + b"".join(_j(v) for v in shape) + b"t(" + b"".join(_j(v) for v in stride) + b"t"
    pkl += b"\x89ccollections\nOrderedDict\n)RtR"
pkl += b"u."
buf = _io.BytesIO()
with _zipfile.ZipFile(buf, "w", _zipfile.ZIP_STORED) as z:
    z.writestr("archive/data.pkl", pkl)
    z.writestr("archive/byteorder", "little")
    for key, (name, (shape, vals)) in enumerate(sorted(tensors.items())):
        z.writestr("archive/data/%d" % key, struct.pack("<%df" % len(vals), *vals))
put("model", "tiny.pth", buf.getvalue())
# The reference checkpoint, when the shared fixtures are beside the repository (not committed).
t7 = os.path.join(here, "..", "..", "shared", "fixtures", "learning3d_exp_pnlk_best_model.t7")
if os.path.exists(t7):
    put("model", "learning3d.t7", open(t7, "rb").read())
