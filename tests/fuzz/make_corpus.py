#!/usr/bin/env python3
"""Writes the fuzzers' seed corpora: small valid files of every format each reader takes, and
truncated copies of them. Usage: make_corpus.py OUTDIR (one folder per target)."""
import os
import struct
import sys

out = sys.argv[1]


def put(target, name, data):
    d = os.path.join(out, target)
    os.makedirs(d, exist_ok=True)
    data = data.encode() if isinstance(data, str) else data
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)
    # truncated copies: half, and all but the last few bytes
    for cut in {len(data) // 2, max(0, len(data) - 3)}:
        with open(os.path.join(d, f"{name}.cut{cut}"), "wb") as f:
            f.write(data[:cut])


V = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0.5)]
F = [(0, 1, 2), (0, 2, 3)]

obj = "# square\n" + "".join(f"v {x} {y} {z}\n" for x, y, z in V) + "vn 0 0 1\nvt 0 0\n"
obj += "f 1 2 3\nf 1/1/1 3/1/1 4/1/1\nf -4 -3 -1\n"
put("mesh_obj", "square.obj", obj)

off = f"OFF\n{len(V)} {len(F) + 1} 0\n" + "".join(f"{x} {y} {z}\n" for x, y, z in V)
off += "".join(f"3 {a} {b} {c}\n" for a, b, c in F) + "4 0 1 2 3\n"
put("mesh_off", "square.off", off)
put("mesh_off", "counts_inline.off", "OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")

head = lambda fmt, nv, nf: (
    f"ply\nformat {fmt} 1.0\ncomment seed\nelement vertex {nv}\nproperty float x\nproperty float y\n"
    f"property float z\nelement face {nf}\nproperty list uchar int vertex_indices\nend_header\n")
ply_ascii = head("ascii", len(V), len(F)) + "".join(f"{x} {y} {z}\n" for x, y, z in V)
ply_ascii += "".join(f"3 {a} {b} {c}\n" for a, b, c in F)
for fmt, e in (("binary_little_endian", "<"), ("binary_big_endian", ">")):
    b = head(fmt, len(V), len(F)).encode()
    for v in V:
        b += struct.pack(e + "3f", *v)
    for f in F:
        b += struct.pack(e + "B3i", 3, *f)
    put("mesh_ply", f"square_{fmt}.ply", b)
    put("points_ply", f"square_{fmt}.ply", b)
put("mesh_ply", "square_ascii.ply", ply_ascii)
put("points_ply", "square_ascii.ply", ply_ascii)
put("points_ply", "vertices_double.ply",
    "ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\n"
    "property uchar red\nend_header\n0 0 0 1\n1 2 3 4\n")

stl_ascii = "solid s\n" + "".join(
    "facet normal 0 0 1\nouter loop\n" + "".join(f"vertex {V[i][0]} {V[i][1]} {V[i][2]}\n" for i in f) +
    "endloop\nendfacet\n" for f in F) + "endsolid s\n"
put("mesh_stl", "square_ascii.stl", stl_ascii)
b = b"\0" * 80 + struct.pack("<I", len(F))
for f in F:
    b += struct.pack("<3f", 0, 0, 1) + b"".join(struct.pack("<3f", *V[i]) for i in f) + b"\0\0"
put("mesh_stl", "square_binary.stl", b)

put("points_xyz", "points.xyz", "# points\n0 0 0\n1 2 3 extra\n\n-1 -2.5 3e2\n")

pcd_head = lambda n, data: (
    f"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\n"
    f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n")
put("points_pcd", "ascii.pcd", pcd_head(3, "ascii") + "0 0 0\n1 2 3\n-1 -2 -3.5\n")
put("points_pcd", "binary.pcd", pcd_head(3, "binary").encode() + struct.pack("<9f", 0, 0, 0, 1, 2, 3, -1, -2, -3.5))


def lzf_literals(data):
    """LZF as literal runs only (what a reader must decode; no back references needed)."""
    out = b""
    for i in range(0, len(data), 32):
        chunk = data[i:i + 32]
        out += bytes([len(chunk) - 1]) + chunk
    return out


# binary_compressed stores the fields one after another: all x, then all y, then all z.
P = [(0, 0, 0), (1, 2, 3), (-1, -2, -3.5)]
raw = b"".join(struct.pack("<3f", *[p[a] for p in P]) for a in range(3))
comp = lzf_literals(raw)
put("points_pcd", "compressed.pcd",
    pcd_head(3, "binary_compressed").encode() + struct.pack("<II", len(comp), len(raw)) + comp)
put("points_pcd", "rgb.pcd",
    "VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\n"
    "DATA ascii\n0 0 0 255\n1 1 1 0\n")

put("rays_csv", "rays.csv", "ox,oy,oz,dx,dy,dz\n0,0,1,0,0,-1\n0.5,0.5,2,0,0,-1\n")
put("rays_csv", "rays_t.csv", "ox,oy,oz,dx,dy,dz,tmin,tmax\n0,0,1,0,0,-1,0,10\n")
