"""Valid datasets in every format, mutations of them, and the outcome of reading a mutation.

Every case is: a valid dataset of one format (written by demosift, or one of the datasets the
real ``lerobot`` wrote under ``../shared/fixtures/lerobot``), one mutation of its files, and
a read with :func:`demosift.load` that also reads every lazy array (images). The outcome is

``error``         a :class:`~demosift.errors.DemosiftError` whose message is one line
``equal``         a load equal to the unmutated dataset's (arrays bit for bit, metadata, ids)
``crash``         any other exception, or a ``DemosiftError`` spanning several lines
``wrong``         a load that differs from the unmutated dataset's, with no error
``undetectable``  ``wrong`` after a byte flip the format has no way to notice: inside the raw
                  data of an HDF5 dataset or a parquet column chunk (neither is checksummed:
                  h5py writes no Fletcher-32 unless asked, pyarrow no page CRC), or inside a
                  JSON text file that is still valid JSON after the flip (JSON has no checksum)

The property the suite asserts is: every outcome is ``error``, ``equal`` or ``undetectable``.
Cases are deterministic in ``(format, base, mutation, seed)``.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from tests.shared_paths import LEROBOT_FIXTURES

import demosift
from demosift.data.frames import as_numpy
from demosift.data.synthetic import make_demos
from demosift.errors import DemosiftError

FIXTURES = LEROBOT_FIXTURES
FORMATS = ("hdf5", "npz", "lerobot_v3", "lerobot_v21", "lerobot_real_v3", "lerobot_real_v21")
N_BASES = 4
"""Valid datasets per demosift-written format (drawn sizes, keys, metadata)."""


# ---------------------------------------------------------------------------- valid datasets
def valid_demos(base: int, *, images: bool) -> demosift.Demonstrations:
    """A small valid dataset; ``base`` picks its sizes, keys and metadata (deterministic)."""
    rng = np.random.default_rng(1000 + base)
    n_ep = int(rng.integers(2, 5))
    demos = make_demos(
        n_ep,
        (2, 7),
        action_dim=int(rng.integers(1, 4)),
        state_dim=int(rng.integers(1, 4)),
        image_size=8 if images else None,
        n_operators=2,
        outlier_fraction=0.2,
        control_hz=float(rng.choice([10.0, 1 / 0.35, 30.0])),
        seed=base,
    )
    n = demos.n_frames
    cv = rng.random(n)
    cv[rng.integers(0, n)] = np.nan  # annotations may hold NaN (a cross-validated error)
    demos = demos.with_annotations(cv_error=cv, flag=np.arange(n) % 2 == 0)
    d = demos.action_dim
    demos = demos.with_meta(
        action_low=np.full(d, -1.5, np.float32),
        action_high=np.full(d, 1.5, np.float32),
        attrs={"env_id": "demosift/Fuzz-v0", "nested": {"a": [1, 2]}},
    )
    demos = demos.with_filter_key("first", [0])
    if base % 2:  # ids that are not arange
        keep = np.ones(demos.n_frames, dtype=bool)
        keep[0] = False
        demos = demos.select(np.arange(demos.n_episodes)[::-1]).keep_frames(keep)
    return demos


def write_v21(v3_root: Path, out: Path) -> Path:
    """Rewrite a LeRobot v3.0 directory as v2.1 (episodes.jsonl, one parquet per episode)."""
    info = json.loads((v3_root / "meta/info.json").read_text())
    episodes = pq.read_table(sorted((v3_root / "meta/episodes").rglob("*.parquet"))[0])
    data = pa.concat_tables(pq.read_table(p) for p in sorted((v3_root / "data").rglob("*.parquet")))
    tasks = pq.read_table(v3_root / "meta/tasks.parquet")
    (out / "meta").mkdir(parents=True)
    info.update(
        codebase_version="v2.1",
        data_path="data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
        video_path=None,
        total_chunks=1,
        total_videos=0,
    )
    info.pop("data_files_size_in_mb", None)
    info.pop("video_files_size_in_mb", None)
    (out / "meta/info.json").write_text(json.dumps(info, indent=4))
    shutil.copyfile(v3_root / "meta/demosift.json", out / "meta/demosift.json")
    lines = []
    ep_col = data.column("episode_index").to_numpy()
    for row in episodes.to_pylist():
        i = row["episode_index"]
        lines.append(
            json.dumps({"episode_index": i, "tasks": row["tasks"], "length": row["length"]})
        )
        path = out / f"data/chunk-000/episode_{i:06d}.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(data.filter(pa.array(ep_col == i)), path)
    (out / "meta/episodes.jsonl").write_text("\n".join(lines) + "\n")
    text = tasks.column(tasks.column_names[-1]).to_pylist()
    (out / "meta/tasks.jsonl").write_text(
        "".join(
            json.dumps({"task_index": int(i), "task": t}) + "\n"
            for i, t in zip(tasks.column("task_index").to_pylist(), text)
        )
    )
    return out


def write_base(fmt: str, base: int, directory: Path) -> Path:
    """Write valid dataset ``base`` of ``fmt`` under ``directory``; returns its path."""
    directory.mkdir(parents=True, exist_ok=True)
    if fmt == "lerobot_real_v3":
        return Path(shutil.copytree(FIXTURES / "images_parquet", directory / "real_v3"))
    if fmt == "lerobot_real_v21":
        return Path(shutil.copytree(FIXTURES / "v21_state_only", directory / "real_v21"))
    demos = valid_demos(base, images=fmt != "npz" or base % 2 == 0)
    with warnings.catch_warnings():  # e.g. LeRobot's integer-fps advice for 1/0.35 Hz
        warnings.simplefilter("ignore")
        return _write_demos(fmt, demos, directory)


def _write_demos(fmt: str, demos: demosift.Demonstrations, directory: Path) -> Path:
    if fmt == "hdf5":
        return demos.save(directory / "d.h5")
    if fmt == "npz":
        return demos.save(directory / "d.npz")
    if fmt == "lerobot_v3":
        return demos.save(directory / "lerobot")
    v3 = demos.save(directory / "v3")
    out = write_v21(v3, directory / "lerobot_v21")
    shutil.rmtree(v3)
    return out


# ---------------------------------------------------------------------------- reading
def read_all(path: Path) -> demosift.Demonstrations:
    """Load and read every lazy array, as a user's first full pass over the data would."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        demos = demosift.load(path)
        for key in demos.observations:
            as_numpy(demos.observations[key])
    return demos


def _same_array(a: Any, b: Any) -> bool:
    a, b = as_numpy(a), as_numpy(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def difference(a: demosift.Demonstrations, b: demosift.Demonstrations) -> str | None:
    """The first field where two datasets differ (arrays bit for bit), or None when equal.

    ``source`` is not compared: it names the copy that was read.
    """
    for name in ("actions", "episode_ends", "frame_ids", "episode_ids"):
        x, y = getattr(a, name, None), getattr(b, name, None)
        if (x is None) != (y is None) or (x is not None and not _same_array(x, y)):
            return name
    for kind in ("observations", "annotations"):
        if list(getattr(a, kind)) != list(getattr(b, kind)):
            return f"{kind} keys {list(getattr(a, kind))} vs {list(getattr(b, kind))}"
        for k in getattr(a, kind):
            if not _same_array(getattr(a, kind)[k], getattr(b, kind)[k]):
                return f"{kind}[{k}]"
    for bound in ("action_low", "action_high"):
        x, y = getattr(a, bound), getattr(b, bound)
        if (x is None) != (y is None) or (x is not None and not _same_array(x, y)):
            return bound

    def plain(value: Any) -> str:
        return json.dumps(value, sort_keys=True, default=str)

    metas = [{k: v for k, v in m.items() if k != "source"} for m in a.episode_meta]
    others = [{k: v for k, v in m.items() if k != "source"} for m in b.episode_meta]
    for i, (m, n) in enumerate(zip(metas, others)):
        if plain(m) != plain(n):
            return f"episode_meta[{i}]: {plain(m)[:80]} vs {plain(n)[:80]}"
    for field in ("control_hz", "action_names", "provenance", "attrs"):
        if plain(getattr(a, field)) != plain(getattr(b, field)):
            return f"{field}: {plain(getattr(a, field))[:80]} vs {plain(getattr(b, field))[:80]}"
    if sorted(a.filter_keys) != sorted(b.filter_keys) or not all(
        np.array_equal(a.filter_keys[k], b.filter_keys[k]) for k in a.filter_keys
    ):
        return "filter_keys"
    return None


def same_data(a: demosift.Demonstrations, b: demosift.Demonstrations) -> bool:
    """Arrays bit for bit, metadata and ids equal (see :func:`difference`)."""
    return difference(a, b) is None


@dataclass
class Outcome:
    label: str
    detail: str = ""


def classify(path: Path, reference: demosift.Demonstrations, undetectable: bool) -> Outcome:
    """Read ``path`` and say how it went (see the module docstring)."""
    try:
        demos = read_all(path)
    except DemosiftError as exc:
        text = str(exc)
        if "\n" in text.strip():
            return Outcome("crash", f"multi-line {type(exc).__name__}: {text[:300]!r}")
        return Outcome("error", text[:300])
    except Exception as exc:  # noqa: BLE001 - the suite counts exactly these
        return Outcome("crash", f"{type(exc).__name__}: {str(exc)[:300]}")
    diff = difference(demos, reference)
    if diff is None:
        return Outcome("equal")
    return Outcome("undetectable" if undetectable else "wrong", diff)


# ---------------------------------------------------------------------------- mutation helpers
@dataclass
class Case:
    fmt: str
    base: int
    mutation: str
    seed: int


def _json_edit(path: Path, edit: Callable[[Any], Any]) -> None:
    path.write_text(json.dumps(edit(json.loads(path.read_text()))))


BAD_NUMBERS: list[Any] = ["10", [10], {"hz": 10}, None, 0, -5, float("nan"), float("inf"), True]
BAD_VALUES: list[Any] = ["x", 3, 2.5, [1, "a"], {"a": 1}, None, True, [[1]], []]


def _pick(rng: np.random.Generator, values: list[Any]) -> Any:
    return values[int(rng.integers(len(values)))]


def _flip_bytes(path: Path, rng: np.random.Generator, data: list[tuple[int, int]]) -> bool:
    """Flip 1..4 random bits of ``path``, all inside the ``data`` ranges (raw array bytes the
    format cannot check) or all outside them (its structure); True for the first kind."""
    raw = bytearray(path.read_bytes())
    if not raw:
        return False
    inside = bool(data) and bool(rng.integers(2))
    in_data = np.zeros(len(raw), dtype=bool)
    for lo, hi in data:
        in_data[lo:hi] = True
    candidates = np.flatnonzero(in_data if inside else ~in_data)
    if candidates.size == 0:
        return False
    for _ in range(int(rng.integers(1, 5))):
        at = int(candidates[int(rng.integers(candidates.size))])
        raw[at] ^= 1 << int(rng.integers(8))
    path.write_bytes(bytes(raw))
    return inside


def _truncate(path: Path, rng: np.random.Generator) -> None:
    size = path.stat().st_size
    with open(path, "r+b") as fh:
        fh.truncate(int(rng.integers(0, max(size, 1))))


def _hdf5_data_ranges(path: Path) -> list[tuple[int, int]]:
    ranges: list[tuple[int, int]] = []

    def visit(_: str, item: Any) -> None:
        if not isinstance(item, h5py.Dataset):
            return
        dsid = item.id
        if item.chunks:
            for i in range(dsid.get_num_chunks()):
                info = dsid.get_chunk_info(i)
                ranges.append((info.byte_offset, info.byte_offset + info.size))
        else:
            offset = dsid.get_offset()
            if offset is not None:
                ranges.append((offset, offset + dsid.get_storage_size()))

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return ranges


def _parquet_data_ranges(path: Path) -> list[tuple[int, int]]:
    meta = pq.ParquetFile(path).metadata
    ranges = []
    for g in range(meta.num_row_groups):
        group = meta.row_group(g)
        for c in range(group.num_columns):
            col = group.column(c)
            start = col.data_page_offset
            if col.dictionary_page_offset is not None:
                start = min(start, col.dictionary_page_offset)
            ranges.append((start, start + col.total_compressed_size))
    return ranges


def _flip_any_file(root: Path, rng: np.random.Generator) -> bool:
    files = sorted(p for p in root.rglob("*") if p.is_file())
    target = files[int(rng.integers(len(files)))]
    if target.suffix == ".parquet":
        return _flip_bytes(target, rng, _parquet_data_ranges(target))
    flipped = _flip_bytes(target, rng, [])
    if target.suffix in (".json", ".jsonl"):
        try:  # JSON text has no checksum: a flip that keeps it valid JSON cannot be detected
            for line in (
                target.read_text().splitlines()
                if target.suffix == ".jsonl"
                else [target.read_text()]
            ):
                if line.strip():
                    json.loads(line)
            return True
        except (ValueError, UnicodeDecodeError):
            return False
    return flipped


# ---------------------------------------------------------------------------- HDF5 mutations
def _h5_meta_field(path: Path, rng: np.random.Generator) -> None:
    field = _pick(
        rng, ["control_hz", "action_low", "action_high", "action_names", "provenance", "attrs"]
    )
    with h5py.File(path, "r+") as f:
        meta = json.loads(f["data"].attrs["demosift_meta"])
        if field == "control_hz":
            meta[field] = _pick(rng, [v for v in BAD_NUMBERS if v is not None])
        elif field in ("action_low", "action_high"):
            meta[field] = _pick(rng, ["low", [0.0] * 9, [[1.0]], "1.0", {"a": 1}, [None]])
        elif field == "action_names":
            meta[field] = _pick(rng, ["abc", [1, 2, 3][: len(meta[field])], {"a": 1}, ["x"] * 9])
        else:
            meta[field] = _pick(
                rng, ["x", 3, [1, 2], True] + ([{"a": 1}] if field != "attrs" else [])
            )
        f["data"].attrs["demosift_meta"] = json.dumps(meta)


def _h5_bounds_swapped(path: Path, rng: np.random.Generator) -> None:
    with h5py.File(path, "r+") as f:
        meta = json.loads(f["data"].attrs["demosift_meta"])
        meta["action_low"], meta["action_high"] = meta["action_high"], meta["action_low"]
        f["data"].attrs["demosift_meta"] = json.dumps(meta)


def _h5_meta_json(path: Path, rng: np.random.Generator) -> None:
    with h5py.File(path, "r+") as f:
        f["data"].attrs["demosift_meta"] = _pick(
            rng, ["{not json", "[1, 2]", "3", '"text"', "null"]
        )


def _h5_episode_meta(path: Path, rng: np.random.Generator) -> None:
    with h5py.File(path, "r+") as f:
        g = f["data"][sorted(f["data"])[0]]
        choice = int(rng.integers(4))
        if choice == 0:
            g.attrs["meta"] = _pick(rng, ["[1]", "3", "{bad", '"x"'])
        else:
            meta = json.loads(g.attrs["meta"])
            key = ["index", "success", "operator"][choice - 1]
            meta[key] = _pick(rng, [[1, 2], {"a": 1}, "yes" if key != "operator" else 7, 2.5])
            g.attrs["meta"] = json.dumps(meta)


def _h5_num_samples(path: Path, rng: np.random.Generator) -> None:
    with h5py.File(path, "r+") as f:
        g = f["data"][sorted(f["data"])[0]]
        g.attrs["num_samples"] = _pick(rng, ["abc", 1.5, np.array([1, 2]), -1, 10**6])


def _h5_format_version(path: Path, rng: np.random.Generator) -> None:
    with h5py.File(path, "r+") as f:
        f["data"].attrs["format_version"] = _pick(rng, ["x", 99, 0, 1.5, np.array([1, 1])])


def _h5_replace(
    path: Path, rng: np.random.Generator, key: str, make: Callable[[h5py.Dataset], Any]
) -> None:
    with h5py.File(path, "r+") as f:
        names = sorted(f["data"])
        g = f["data"][names[int(rng.integers(len(names)))]]
        old = g[key]
        value = make(old)
        del g[key]
        if isinstance(value, str) and value == "group":
            g.create_group(key).create_dataset("x", data=np.zeros(3))
        elif isinstance(value, h5py.SoftLink | h5py.ExternalLink):
            g[key] = value
        elif isinstance(value, dict):
            g.create_dataset(key, **value)
        else:
            g.create_dataset(key, data=value)


def _h5_actions(path: Path, rng: np.random.Generator) -> None:
    def make(old: h5py.Dataset) -> Any:
        a = old[()]
        return _pick(
            rng,
            [
                a.astype(np.complex64) + 1j,
                a[:, 0],
                a[:, :, None],
                np.array([[str(v) for v in r] for r in a]).astype("S"),
                np.where(np.arange(a.size).reshape(a.shape) == 0, np.nan, a).astype(a.dtype),
                np.full_like(a, np.inf),
                "group",
                h5py.SoftLink("/nowhere/actions"),
                h5py.ExternalLink("missing.h5", "/x"),
                a[: max(len(a) - 1, 0)],
                {"shape": (10**10, a.shape[1]), "dtype": "f8", "chunks": (1024, a.shape[1])},
                {"shape": (len(a), 2**40), "dtype": "f4", "chunks": (1, 1024)},
                a.astype(np.float16),  # one episode's dtype differs from the others'
                np.zeros((0, a.shape[1]), a.dtype),
            ],
        )

    _h5_replace(path, rng, "actions", make)


def _h5_obs(path: Path, rng: np.random.Generator) -> None:
    key = _pick(rng, ["obs/state", "obs/image", "annotations/mistake", "annotations/cv_error"])
    with h5py.File(path, "r") as f:
        present = key in f["data"][sorted(f["data"])[0]]
    if not present:
        key = "obs/state"

    def make(old: h5py.Dataset) -> Any:
        shape = old.shape
        a = old[()]
        options: list[Any] = [
            a[:-1] if len(a) > 1 else np.concatenate([a, a]),
            {"shape": (10**10, *shape[1:]), "dtype": old.dtype, "chunks": (1, *shape[1:])},
            h5py.SoftLink("/data/none"),
            "group",
            np.asarray(a, dtype=np.complex64) if a.dtype.kind == "f" else a.astype(np.int64),
        ]
        if len(shape) >= 3:  # an image: huge frames, wrong channels
            options += [
                {"shape": (shape[0], 2**20, 2**20, 3), "dtype": "u1", "chunks": (1, 64, 64, 3)},
                a[..., :2],
            ]
        elif a.dtype.kind == "f" and key == "obs/state":
            options.append(
                np.where(np.arange(a.size).reshape(a.shape) == 0, np.nan, a).astype(a.dtype)
            )
        return _pick(rng, options)

    _h5_replace(path, rng, key, make)


def _h5_episodes(path: Path, rng: np.random.Generator) -> None:
    with h5py.File(path, "r+") as f:
        names = sorted(f["data"])
        choice = int(rng.integers(5))
        if choice == 0:
            del f["data"][names[int(rng.integers(len(names)))]]
        elif choice == 1:
            f.copy(f["data"][names[0]], f["data"], name="demo_999")
        elif choice == 2:
            f["data"].attrs["total"] = _pick(rng, [-1, 10**12, "x", 1.5, 0])
        elif choice == 3:
            f["data"].create_group("notes")
        else:
            f["data"][names[0]]["obs"].create_dataset("extra", data=np.zeros(3))


def _h5_mask(path: Path, rng: np.random.Generator) -> None:
    with h5py.File(path, "r+") as f:
        mask = f.require_group("mask")
        if "first" in mask:
            del mask["first"]
        value = _pick(
            rng, [np.array([b"demo_999"]), np.array([0, 1]), "group", np.array([[b"demo_0"]])]
        )
        if isinstance(value, str):
            mask.create_group("first")
        else:
            mask.create_dataset("first", data=value)


def _h5_ids(path: Path, rng: np.random.Generator) -> None:
    with h5py.File(path, "r+") as f:
        names = sorted(f["data"])
        g = f["data"][names[0]]
        choice = int(rng.integers(4))
        if choice == 0 and len(names) > 1:
            f["data"][names[1]].attrs["episode_id"] = g.attrs.get("episode_id", 0)
        elif choice == 1:
            g.attrs["episode_id"] = _pick(rng, ["x", 1.5, np.array([1, 2])])
        elif choice == 2 and "frame_ids" in g:
            ids = g["frame_ids"][()]
            del g["frame_ids"]
            g.create_dataset(
                "frame_ids", data=np.zeros_like(ids) if len(ids) > 1 else ids.astype("f8")
            )
        else:
            if "frame_ids" in g:
                del g["frame_ids"]
            g.create_dataset("frame_ids", data=np.arange(10**3))


def _h5_flip(path: Path, rng: np.random.Generator) -> bool:
    return _flip_bytes(path, rng, _hdf5_data_ranges(path))


# ---------------------------------------------------------------------------- NPZ mutations
def _npz_rewrite(path: Path, edit: Callable[[dict[str, np.ndarray]], None]) -> None:
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    edit(arrays)
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def _npz_meta_field(path: Path, rng: np.random.Generator) -> None:
    field = _pick(
        rng,
        [
            "control_hz",
            "action_low",
            "action_names",
            "provenance",
            "attrs",
            "filter_keys",
            "episode_meta",
            "format_version",
        ],
    )

    def edit(arrays: dict[str, np.ndarray]) -> None:
        meta = json.loads(str(arrays["meta"]))
        if field == "control_hz":
            meta[field] = _pick(rng, [v for v in BAD_NUMBERS if v is not None])
        elif field == "episode_meta":
            meta[field] = _pick(rng, ["x", [1] * len(meta[field]), meta[field][:-1], {"a": 1}])
        elif field == "filter_keys":
            meta[field] = _pick(rng, ["x", {"k": "abc"}, {"k": [99]}, {"k": [0.5]}, [1]])
        elif field == "format_version":
            meta[field] = _pick(rng, ["1", 2, None, 1.5])
        elif field == "action_low":
            meta[field] = _pick(rng, ["low", [0.0] * 9, "1.0", [None], [9.0] * len(meta[field])])
        else:
            meta[field] = _pick(rng, [v for v in BAD_VALUES if not isinstance(v, dict)])
            if field == "action_names" and meta[field] is None:
                meta[field] = "abc"
            if field in ("provenance", "attrs") and meta[field] in (None, [], {}):
                meta[field] = "x"
        arrays["meta"] = np.array(json.dumps(meta))

    _npz_rewrite(path, edit)


def _npz_meta_raw(path: Path, rng: np.random.Generator) -> None:
    def edit(arrays: dict[str, np.ndarray]) -> None:
        arrays["meta"] = _pick(
            rng,
            [np.array("{bad"), np.array(3), np.array(["{}", "{}"]), np.array("[1]"), np.zeros(2)],
        )

    _npz_rewrite(path, edit)


def _npz_ends(path: Path, rng: np.random.Generator) -> None:
    def edit(arrays: dict[str, np.ndarray]) -> None:
        ends = arrays["episode_ends"]
        arrays["episode_ends"] = _pick(
            rng,
            [
                ends.astype(np.float64) - 0.5,
                ends[::-1].copy(),
                ends + 1,
                ends[:, None],
                -ends,
                ends.astype(str),
                np.r_[ends[:-1], ends[-1] - 1],
                ends.astype(np.float64),  # integral floats: harmless or refused
            ],
        )

    _npz_rewrite(path, edit)


def _npz_arrays(path: Path, rng: np.random.Generator) -> None:
    def edit(arrays: dict[str, np.ndarray]) -> None:
        key = _pick(rng, [k for k in arrays if k not in ("meta", "episode_ends")])
        a = arrays[key]
        options: list[Any] = [
            a[:-1],
            a.astype(np.complex64) + 1j if a.dtype.kind in "fiu" else a[:-1],
        ]
        if a.ndim >= 1 and a.dtype.kind == "f" and not key.startswith("ann/"):  # NaN is invalid
            b = a.copy()
            b.reshape(-1)[0] = np.nan
            options.append(b)
        options += [a.astype(str), np.zeros(()), a[..., None]]
        arrays[key] = _pick(rng, options)

    _npz_rewrite(path, edit)


def _npz_missing_extra(path: Path, rng: np.random.Generator) -> None:
    def edit(arrays: dict[str, np.ndarray]) -> None:
        if rng.integers(2):
            del arrays[_pick(rng, sorted(arrays))]
        else:
            arrays[_pick(rng, ["junk", "obs/extra", "ann/extra"])] = np.zeros(3)

    _npz_rewrite(path, edit)


def _npz_huge_header(path: Path, rng: np.random.Generator) -> None:
    """A member whose .npy header declares a huge array over a few bytes of data."""
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    name = _pick(rng, sorted(members))
    shape = _pick(rng, [(10**12, 2), (2**31, 2**20), (10**6, 10**3)])
    header = {"descr": "<f8", "fortran_order": False, "shape": shape}
    buf = tempfile.SpooledTemporaryFile()
    np.lib.format.write_array_header_1_0(buf, header)
    buf.seek(0)
    members[name] = buf.read() + b"\0" * 64
    with zipfile.ZipFile(path, "w") as zf:
        for n, data in members.items():
            zf.writestr(n, data)


def _npz_flip(path: Path, rng: np.random.Generator) -> bool:
    _flip_bytes(path, rng, [])
    return False  # zip stores a CRC-32 of every member: every flip is detectable


# ---------------------------------------------------------------------------- LeRobot mutations
def _data_files(root: Path) -> list[Path]:
    return sorted((root / "data").rglob("*.parquet"))


def _episodes_file(root: Path) -> Path | None:
    files = (
        sorted((root / "meta/episodes").rglob("*.parquet"))
        if (root / "meta/episodes").is_dir()
        else []
    )
    return files[0] if files else None


def _table_edit(path: Path, edit: Callable[[pa.Table], pa.Table]) -> None:
    table = pq.read_table(path)
    pq.write_table(edit(table), path)


def _set_column(table: pa.Table, name: str, values: Any) -> pa.Table:
    i = table.column_names.index(name)
    return table.set_column(
        i, name, pa.array(values) if not isinstance(values, pa.Array | pa.ChunkedArray) else values
    )


def _lr_info(root: Path, rng: np.random.Generator) -> None:
    def edit(info: dict[str, Any]) -> Any:
        choice = int(rng.integers(10))
        if choice == 0:
            info["fps"] = _pick(rng, BAD_NUMBERS)
        elif choice == 1:
            info["features"] = _pick(rng, [[1, 2], "features", None, {}])
        elif choice == 2:
            name = _pick(rng, sorted(info["features"]))
            info["features"][name] = _pick(rng, ["float32", [1], None])
        elif choice == 3:
            name = _pick(rng, sorted(k for k in info["features"] if k not in ("timestamp",)))
            spec = info["features"][name]
            spec["shape"] = _pick(
                rng, [[spec["shape"][0] + 1], [], "x", [-1], [10**12], [2**20, 2**20, 3]]
            )
        elif choice == 4:
            name = _pick(rng, sorted(info["features"]))
            info["features"][name]["dtype"] = _pick(
                rng, ["image", "int64", "float64", "string", "video", 7]
            )
        elif choice == 5:
            key = _pick(rng, ["total_frames", "total_episodes", "total_tasks"])
            info[key] = _pick(
                rng, [info.get(key, 0) + 1, -1, "x", 1.5, max(info.get(key, 1) - 1, 0)]
            )
        elif choice == 6:
            info["data_path"] = _pick(
                rng, ["data/{foo}.parquet", "data/{chunk_index:03d", 5, "../../etc/{x}"]
            )
        elif choice == 7:
            info["chunks_size"] = _pick(rng, [0.5, 0, "x", -1, None])
        elif choice == 8:
            info["codebase_version"] = _pick(rng, ["v9.0", 3, None, "v3"])
        else:
            return _pick(rng, [[1], "info", 3])
        return info

    _json_edit(root / "meta/info.json", edit)


def _lr_episodes(root: Path, rng: np.random.Generator) -> None:
    episodes = _episodes_file(root)
    if episodes is None:  # v2.1: episodes.jsonl
        path = root / "meta/episodes.jsonl"
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        choice = int(rng.integers(6))
        i = int(rng.integers(len(rows)))
        if choice == 0:
            del rows[i]
        elif choice == 1:
            rows[i]["length"] = _pick(rng, [rows[i]["length"] + 1, "x", 1.5, -1, None])
        elif choice == 2:
            rows[i]["tasks"] = _pick(rng, ["push", 3, [1, 2], {"a": 1}])
        elif choice == 3:
            rows[i]["episode_index"] = _pick(
                rng, [rows[(i + 1) % len(rows)]["episode_index"], "x", 1.5, -1]
            )
        elif choice == 4:
            path.write_text(path.read_text() + "{bad json\n")
            return
        else:
            rows.append(dict(rows[i], episode_index=rows[i]["episode_index"] + 1000))
        path.write_text("".join(json.dumps(r) + "\n" for r in rows))
        return

    def edit(table: pa.Table) -> pa.Table:
        choice = int(rng.integers(7))
        n = table.num_rows
        i = int(rng.integers(n))
        if choice == 0:
            return table.filter(pa.array(np.arange(n) != i))
        if choice == 1:
            lengths = table.column("length").to_pylist()
            lengths[i] += 1
            return _set_column(table, "length", pa.array(lengths, pa.int64()))
        if choice == 2 and "demosift/meta" in table.column_names:
            values = table.column("demosift/meta").to_pylist()
            values[i] = _pick(rng, ["{bad", "[1]", "3", json.dumps({"index": "x"})])
            return _set_column(table, "demosift/meta", pa.array(values, pa.string()))
        if choice == 3:
            return _set_column(table, "tasks", pa.array(["push"] * n, pa.string()))
        if choice == 4:
            values = table.column("episode_index").to_pylist()
            values[i] = values[(i + 1) % n] if n > 1 else values[i] + 5
            return _set_column(table, "episode_index", pa.array(values, pa.int64()))
        if choice == 5:
            values = table.column("data/file_index").to_pylist()
            values[i] += 1
            return _set_column(table, "data/file_index", pa.array(values, pa.int64()))
        return pa.concat_tables([table, table.slice(i, 1)])

    _table_edit(episodes, edit)


def _lr_data(root: Path, rng: np.random.Generator) -> None:
    files = _data_files(root)
    path = files[int(rng.integers(len(files)))]

    def edit(table: pa.Table) -> pa.Table:
        n = table.num_rows
        choice = int(rng.integers(10))
        if choice == 0:
            return _set_column(table, "frame_index", pa.array(np.zeros(n, np.int64)))
        if choice == 1:
            ts = table.column("timestamp").to_numpy().copy()
            ts[int(rng.integers(n))] = _pick(rng, [np.nan, np.inf, -1.0, 1e6])
            return _set_column(table, "timestamp", pa.array(ts))
        if choice == 2:
            ep = table.column("episode_index").to_numpy().copy()
            ep[int(rng.integers(n))] += _pick(rng, [1, 1000])
            return _set_column(table, "episode_index", pa.array(ep))
        if choice == 3:  # a vector column stored as scalars, or a scalar one as pairs
            col = table.column("action").combine_chunks()
            if pa.types.is_fixed_size_list(col.type) or pa.types.is_list(col.type):
                first = col.flatten().to_numpy()
                width = len(first) // n
                return _set_column(table, "action", pa.array(first.reshape(n, width)[:, 0].copy()))
            pairs = np.repeat(col.to_numpy(), 2)
            return _set_column(
                table, "action", pa.FixedSizeListArray.from_arrays(pa.array(pairs), 2)
            )
        if choice == 4:
            return table.slice(0, max(n - 1, 0))
        if choice == 5:
            return pa.concat_tables([table, table.slice(0, 1)])
        if choice == 6:
            idx = table.column("index").to_numpy().copy()
            idx[0] = idx[0] + _pick(rng, [5, 10**9])
            return _set_column(table, "index", pa.array(idx))
        if choice == 7:
            name = _pick(
                rng,
                [c for c in table.column_names if c.startswith(("observation.state", "action"))],
            )
            col = table.column(name).combine_chunks()
            mask = np.zeros(n, bool)
            mask[int(rng.integers(n))] = True
            values = col.to_pylist()
            values = [None if m else v for v, m in zip(values, mask)]
            return _set_column(table, name, pa.array(values, col.type))
        if choice == 8 and "observation.image" in table.column_names:
            col = table.column("observation.image").combine_chunks()
            data = col.field("bytes").to_pylist()
            k = int(rng.integers(n))
            data[k] = _pick(rng, [b"not a png", data[k][: len(data[k]) // 2], _png_of_size(rng)])
            arr = pa.StructArray.from_arrays(
                [pa.array(data, pa.binary()), col.field("path")], names=["bytes", "path"]
            )
            return _set_column(table, "observation.image", arr)
        name = _pick(rng, ["observation.state", "action"])
        if name not in table.column_names:
            return table
        col = table.column(name).combine_chunks()
        is_list = pa.types.is_fixed_size_list(col.type) or pa.types.is_list(col.type)
        flat = (col.flatten() if is_list else col).to_numpy().astype(np.float64)
        flat[int(rng.integers(len(flat)))] = np.nan
        if not is_list:
            return _set_column(table, name, pa.array(flat.astype(np.float32)))
        width = len(flat) // n
        return _set_column(
            table, name, pa.FixedSizeListArray.from_arrays(pa.array(flat.astype(np.float32)), width)
        )

    _table_edit(path, edit)


def _png_of_size(rng: np.random.Generator) -> bytes:
    import io

    from PIL import Image

    buf = io.BytesIO()
    size = int(rng.integers(2, 6))
    Image.fromarray(np.zeros((size, size + 1, 3), np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def _lr_demosift_meta(root: Path, rng: np.random.Generator) -> None:
    path = root / "meta/demosift.json"
    if not path.is_file():
        return _lr_info(root, rng)

    def edit(meta: dict[str, Any]) -> Any:
        field = _pick(
            rng,
            [
                "control_hz",
                "action_low",
                "action_names",
                "provenance",
                "attrs",
                "filter_keys",
                "format_version",
            ],
        )
        if field == "control_hz":
            meta[field] = _pick(rng, [v for v in BAD_NUMBERS if v is not None])
        elif field == "filter_keys":
            meta[field] = _pick(rng, ["x", {"k": "abc"}, {"k": [99]}, {"k": [0.5]}])
        elif field == "format_version":
            meta[field] = _pick(rng, ["1", 2, None])
        elif field == "action_low":
            meta[field] = _pick(rng, ["low", [0.0] * 9, [9.0] * len(meta[field] or [0])])
        else:
            meta[field] = _pick(rng, ["x", 3, [1, 2], True, "abc"])
        return meta

    _json_edit(path, edit)
    return None


def _lr_tasks(root: Path, rng: np.random.Generator) -> None:
    if (root / "meta/tasks.parquet").is_file():
        path = root / "meta/tasks.parquet"
        if rng.integers(2):
            path.unlink()
        else:
            pq.write_table(pa.table({"x": [1, 2]}), path)
    else:
        path = root / "meta/tasks.jsonl"
        path.write_text(_pick(rng, ["{bad\n", '{"task_index": "x", "task": 3}\n', ""]))


def _lr_missing_file(root: Path, rng: np.random.Generator) -> None:
    files = sorted(p for p in root.rglob("*") if p.is_file())
    files[int(rng.integers(len(files)))].unlink()


def _lr_flip(root: Path, rng: np.random.Generator) -> bool:
    return _flip_any_file(root, rng)


def _lr_truncate(root: Path, rng: np.random.Generator) -> None:
    files = sorted(p for p in root.rglob("*") if p.is_file())
    _truncate(files[int(rng.integers(len(files)))], rng)


HDF5_MUTATIONS: dict[str, Callable[[Path, np.random.Generator], Any]] = {
    "meta_field_type": _h5_meta_field,
    "bounds_swapped": _h5_bounds_swapped,
    "meta_json": _h5_meta_json,
    "episode_meta": _h5_episode_meta,
    "num_samples": _h5_num_samples,
    "format_version": _h5_format_version,
    "actions": _h5_actions,
    "obs_and_annotations": _h5_obs,
    "missing_extra_episodes": _h5_episodes,
    "mask": _h5_mask,
    "ids": _h5_ids,
    "byte_flip": _h5_flip,
    "truncate": _truncate,
}
NPZ_MUTATIONS: dict[str, Callable[[Path, np.random.Generator], Any]] = {
    "meta_field_type": _npz_meta_field,
    "meta_raw": _npz_meta_raw,
    "episode_ends": _npz_ends,
    "arrays": _npz_arrays,
    "missing_extra": _npz_missing_extra,
    "huge_header": _npz_huge_header,
    "byte_flip": _npz_flip,
    "truncate": _truncate,
}
LEROBOT_MUTATIONS: dict[str, Callable[[Path, np.random.Generator], Any]] = {
    "info": _lr_info,
    "episodes": _lr_episodes,
    "data": _lr_data,
    "demosift_meta": _lr_demosift_meta,
    "tasks": _lr_tasks,
    "missing_file": _lr_missing_file,
    "byte_flip": _lr_flip,
    "truncate": _lr_truncate,
}


def mutations(fmt: str) -> dict[str, Callable[[Path, np.random.Generator], Any]]:
    if fmt == "hdf5":
        return HDF5_MUTATIONS
    if fmt == "npz":
        return NPZ_MUTATIONS
    return LEROBOT_MUTATIONS


# ---------------------------------------------------------------------------- running cases
class Corpus:
    """Valid bases written once into a temporary directory; each case mutates a copy."""

    def __init__(self, directory: Path | None = None) -> None:
        self._tmp = None if directory is not None else tempfile.TemporaryDirectory(prefix="fuzz-")
        self.root = Path(directory if directory is not None else self._tmp.name)
        self._bases: dict[tuple[str, int], tuple[Path, demosift.Demonstrations]] = {}
        self._counter = 0

    def bases(self, fmt: str) -> int:
        return 1 if fmt.startswith("lerobot_real") else N_BASES

    def base(self, fmt: str, base: int) -> tuple[Path, demosift.Demonstrations]:
        key = (fmt, base)
        if key not in self._bases:
            path = write_base(fmt, base, self.root / "bases" / f"{fmt}-{base}")
            self._bases[key] = (path, read_all(path))
        return self._bases[key]

    def run(self, case: Case) -> Outcome:
        path, reference = self.base(case.fmt, case.base % self.bases(case.fmt))
        self._counter += 1
        work = self.root / "cases" / str(self._counter)
        work.mkdir(parents=True)
        target = work / path.name
        if path.is_dir():
            shutil.copytree(path, target)
        else:
            shutil.copyfile(path, target)
        try:
            rng = np.random.default_rng(case.seed)
            undetectable = bool(mutations(case.fmt)[case.mutation](target, rng))
            return classify(target, reference, undetectable)
        finally:
            shutil.rmtree(work, ignore_errors=True)

    def close(self) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()


def case_list(n: int, seed: int = 0) -> list[Case]:
    """``n`` cases spread evenly over formats and mutations (deterministic in ``seed``)."""
    rng = np.random.default_rng(seed)
    cases = []
    for i in range(n):
        fmt = FORMATS[i % len(FORMATS)]
        names = sorted(mutations(fmt))
        mutation = names[(i // len(FORMATS)) % len(names)]
        cases.append(Case(fmt, int(rng.integers(N_BASES)), mutation, int(rng.integers(2**31))))
    return cases
