"""A GroupTracker's journal on disk (`GroupTracker.save` / `load`): HDF5, arrays and one TOML
string, nothing pickled. Layout: attrs format="gipgraph.tracker", version=1, config (the solver
TOML), ids; datasets anchors (A, 3), frames_per_update (U, P), ranges_per_update (U,),
ranges/{t,pa,ja,pb,jb,d}, people/<index>/<prior field>. Loading replays the updates, so the file
and the load time grow with the session."""

from __future__ import annotations

import tomllib

import numpy as np

from gipgraph.graph.ranges import RANGE_FIELDS
from gipgraph.io.errors import FileFormatError, open_h5

FORMAT, VERSION = "gipgraph.tracker", 1
# Prior fields added after version 1 was written, and what a file without one loads there: what a
# prior of that time stated (no persistent velocity error; the solver's imu_sigma).
LATER_FIELDS = {"vel_bias_sigma": 0.0, "imu_sigma": np.nan}


def save_tracker(tracker, path) -> None:
    """Write `tracker.journal()` to path through a temporary file."""
    import h5py

    from gipgraph.config import to_toml
    from gipgraph.io.atomic import atomic_path

    j = tracker.journal()
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"], f.attrs["version"] = FORMAT, VERSION
        f.attrs["config"], f.attrs["ids"] = to_toml(j.config), j.ids
        f["anchors"], f["frames_per_update"], f["ranges_per_update"] = j.anchors, j.frames_per_update, j.ranges_per_update
        for name in RANGE_FIELDS:
            f[f"ranges/{name}"] = getattr(j.ranges, name)
        for p, data in enumerate(j.frames):
            for k, v in data.items():
                f[f"people/{p}/{k}"] = v


def load_tracker(path):
    """The tracker `save_tracker` wrote, replayed; errors name the file and field."""
    from gipgraph.config import ConfigError, from_dict
    from gipgraph.graph.config import SolverConfig
    from gipgraph.graph.ranges import Ranges
    from gipgraph.graph.tracker import GroupTracker, TrackerJournal
    from gipgraph.priors import PRIOR_FIELDS

    with open_h5(path, FORMAT, VERSION) as f:
        field = "/"
        try:
            field = "/ attrs config"
            cfg = from_dict(SolverConfig, tomllib.loads(str(f.attrs["config"])), where="config")
            field = "/ attrs ids"
            ids = [str(i) for i in f.attrs["ids"]]
            arrays = {}
            for name in ("anchors", "frames_per_update", "ranges_per_update",
                         *(f"ranges/{r}" for r in RANGE_FIELDS),
                         *(f"people/{p}/{k}" for p in range(len(ids)) for k in PRIOR_FIELDS)):
                field = f"/{name}"
                group, _, key = name.rpartition("/")
                if key in LATER_FIELDS and name not in f:  # written before the field existed
                    arrays[name] = np.full(len(f[group + "/t"]), LATER_FIELDS[key])
                else:
                    arrays[name] = np.asarray(f[name][()])
        except KeyError:
            raise FileFormatError(path, field, "missing") from None
        except (ConfigError, tomllib.TOMLDecodeError) as exc:
            raise FileFormatError(path, field, str(exc)) from None
    counts, n_rows = arrays["frames_per_update"], arrays["ranges_per_update"]
    if counts.shape != (len(n_rows), len(ids)):
        raise FileFormatError(path, "/frames_per_update", f"shape {counts.shape}, expected ({len(n_rows)}, {len(ids)})")
    journal = TrackerJournal(cfg, ids, arrays["anchors"].reshape(-1, 3), counts, n_rows,
                             Ranges(*(arrays[f"ranges/{r}"] for r in RANGE_FIELDS)),
                             [{k: arrays[f"people/{p}/{k}"] for k in PRIOR_FIELDS} for p in range(len(ids))])
    return GroupTracker.replay(journal)
