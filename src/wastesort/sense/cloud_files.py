"""Point clouds from files a real depth camera's tools write: PCD (ASCII, binary or LZF
binary_compressed, as PCL saves by default), PLY, NPY.

`load_cloud` reads x, y, z; `load_pcd_fields` every field of a PCD, such as the per-point
`label` of a segmentation data set.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wastesort.errors import WastesortError

_PCD_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4",
              ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4"}  # fmt: skip


def load_cloud(path: Path) -> np.ndarray:
    """(N, 3) float points; rows with a NaN or infinite coordinate are kept for the caller."""
    path = Path(path)
    if not path.is_file():
        raise WastesortError(f"{path}: no such file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".pcd":
            return _load_pcd(path)
        if suffix == ".npy":
            p = np.load(path, allow_pickle=False)
        elif suffix == ".ply":
            import trimesh

            p = np.asarray(trimesh.load(path, process=False).vertices)
        else:
            raise WastesortError(f"{path}: unknown cloud format {suffix!r}; use .pcd, .ply or .npy")
    except WastesortError:
        raise
    except Exception as e:
        raise WastesortError(f"{path}: cannot read ({type(e).__name__}: {e})") from None
    p = np.asarray(p, float)
    if p.ndim != 2 or p.shape[1] < 3:
        raise WastesortError(f"{path}: expected an (N, 3) array of points, got shape {p.shape}")
    return p[:, :3]


def _load_pcd(path: Path) -> np.ndarray:
    fields = load_pcd_fields(path)
    return np.stack([fields["x"], fields["y"], fields["z"]], 1).astype(float)


def load_pcd_fields(path: Path) -> dict[str, np.ndarray]:
    """Every field of a PCD file, one array per field (a field with COUNT > 1 as (N, COUNT))."""
    if not Path(path).is_file():
        raise WastesortError(f"{path}: no such file")
    try:
        return _pcd_fields(Path(path))
    except WastesortError:
        raise
    except Exception as e:
        raise WastesortError(f"{path}: cannot read ({type(e).__name__}: {e})") from None


def _pcd_fields(path: Path) -> dict[str, np.ndarray]:
    raw = path.read_bytes()
    header: dict[str, list[str]] = {}
    offset = 0
    for line in raw.split(b"\n"):
        offset += len(line) + 1
        text = line.decode("ascii", "replace").strip()
        if not text or text.startswith("#"):
            continue
        key, *values = text.split()
        header[key.upper()] = values
        if key.upper() == "DATA":
            break
    try:
        fields = header["FIELDS"]
        sizes = [int(s) for s in header["SIZE"]]
        types = header["TYPE"]
        counts = [int(c) for c in header.get("COUNT", ["1"] * len(fields))]
        n = int(header["POINTS"][0]) if "POINTS" in header else int(header["WIDTH"][0])
        data = header["DATA"][0].lower()
        columns = [
            (f, np.dtype(_PCD_TYPES[(t.upper(), s)]), k)
            for f, s, t, k in zip(fields, sizes, types, counts, strict=True)
        ]
    except (KeyError, IndexError, ValueError) as e:
        raise WastesortError(f"{path}: PCD header incomplete ({e})") from None
    missing = [a for a in "xyz" if a not in fields]
    if missing:
        raise WastesortError(f"{path}: PCD has no field {missing[0]!r}")
    if data == "ascii":
        rows = np.loadtxt(raw[offset:].decode("ascii").splitlines(), ndmin=2)[:n]
        at = np.cumsum([0] + counts)
        return {
            f: rows[:, a : a + k].astype(dt).squeeze(1) if k == 1 else rows[:, a : a + k]
            for (f, dt, k), a in zip(columns, at)
        }
    if data == "binary":
        dtype = np.dtype([(f, dt, (k,)) if k > 1 else (f, dt) for f, dt, k in columns])
        if len(raw) - offset < n * dtype.itemsize:
            raise WastesortError(f"{path}: PCD data shorter than its {n} points")
        rec = np.frombuffer(raw, dtype, count=n, offset=offset)
        return {f: np.array(rec[f]) for f, _, _ in columns}
    if data == "binary_compressed":
        return _binary_compressed(path, raw[offset:], columns, n)
    raise WastesortError(f"{path}: PCD data '{data}' not supported; use ascii or binary")


def _binary_compressed(path: Path, body: bytes, columns, n: int) -> dict[str, np.ndarray]:
    """PCL's binary_compressed: two uint32 sizes (compressed, uncompressed), then LZF data that
    holds each field's values for all points together, field after field."""
    import lzf

    sizes = np.frombuffer(body[:8], "<u4") if len(body) >= 8 else ()
    expected = n * sum(dt.itemsize * k for _, dt, k in columns)
    if len(sizes) < 2 or sizes[0] > len(body) - 8 or sizes[1] != expected:
        raise WastesortError(f"{path}: PCD binary_compressed data is cut short or inconsistent")
    try:
        flat = lzf.decompress(body[8 : 8 + int(sizes[0])], int(sizes[1]))
    except Exception as e:  # lzf raises ValueError on corrupt input
        raise WastesortError(f"{path}: PCD binary_compressed data is corrupt ({e})") from None
    if flat is None or len(flat) != expected:
        raise WastesortError(f"{path}: PCD binary_compressed data is corrupt")
    out, at = {}, 0
    for f, dt, k in columns:
        a = np.frombuffer(flat, dt, count=n * k, offset=at)
        out[f] = a.reshape(n, k) if k > 1 else a.copy()
        at += n * k * dt.itemsize
    return out


def save_pcd(path: Path, p: np.ndarray, binary: bool = True) -> None:
    """Write x, y, z as a PCD v0.7 file (what PCL, ROS and Open3D read)."""
    p = np.asarray(p, np.float32).reshape(-1, 3)
    head = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\n"
        f"TYPE F F F\nCOUNT 1 1 1\nWIDTH {len(p)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
        f"POINTS {len(p)}\nDATA {'binary' if binary else 'ascii'}\n"
    )
    with open(path, "wb") as f:
        f.write(head.encode())
        if binary:
            f.write(p.tobytes())
        else:
            f.write("".join(f"{x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in p).encode())
