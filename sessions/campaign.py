"""`hil campaign SPEC.toml`: one procedure over seeds and dispersed parameters, on the in-process loop.

A spec names the procedure, the number of runs, a base seed, fixed procedure parameters and rig-config overrides,
and the dispersions: each a procedure parameter (`params.NAME`) or a rig-config key (`rig.TABLE.KEY`, list items by
index: `rig.em.thrusters.units.1.efficiency`) with a distribution (`{ normal = [mean, sigma] }`,
`{ uniform = [low, high] }`, `{ choice = [a, b, ...] }`). Run i has seed `seed + i` and draws its values from
that seed alone, so its row (seed and values) is all it takes to fly it again, here (`hil campaign rerun`) or on
the whole testbed (`hil run`, the command the rerun prints).

Runs go to Dask: a local cluster of worker processes by default (one per core, loopback only, no dashboard), or an
existing cluster with `--scheduler tcp://HOST:8786` (`dask scheduler` on one machine, `dask worker
tcp://HOST:8786` on the others, each with the testbed installed). Dask rather than Ray: pure Python and a pip
install, no object store or daemon to run for what is a map of independent functions, and its scheduler CLI is
one command. `--workers 0` runs in this process (tests, debugging).

Out: `campaign.csv` (one row per run: run, seed, each dispersed value, verdict, figures), `campaign.json` (the
spec and the summary), and plots: verdict rate with its 95 % interval, the distribution of each figure, and the
sensitivity of each figure to each dispersed value (Spearman rank correlation).
"""

from __future__ import annotations

import csv
import json
import math
import tempfile
import time
import tomllib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bridge.attitude import converged_s
from bridge.tables import merge
from sessions.files import unused_path

FIGURES = ("attitude_error_deg_final", "attitude_error_deg_rms", "rate_error_deg_s_final", "attitude_converged_s",
           "rate_converged_s", "duration_s", "real_time_factor")
DISTRIBUTIONS = ("normal", "uniform", "choice")


class CampaignError(ValueError):
    """A spec or table that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class Spec:
    procedure: str
    runs: int
    seed: int
    params: dict[str, Any] = field(default_factory=dict)      # fixed procedure parameters
    rig: dict[str, Any] = field(default_factory=dict)         # fixed rig-config overrides (tables)
    disperse: dict[str, dict[str, list]] = field(default_factory=dict)
    source: str = "<spec>"

    @classmethod
    def load(cls, path: str | Path) -> Spec:
        p = Path(path)
        try:
            data = tomllib.loads(p.read_text())
        except OSError as exc:
            raise CampaignError(f"{p}: cannot read: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise CampaignError(f"{p}: not valid TOML: {exc}") from None
        return cls.from_dict(data, str(p))

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<spec>") -> Spec:
        from sessions.procedures import PROCEDURES, ParamError

        known = {"procedure", "runs", "seed", "params", "rig", "disperse"}
        for key in data:
            if key not in known:
                raise CampaignError(f"{source}: [{key}] unknown key (known: {', '.join(sorted(known))})")
        name = data.get("procedure")
        if name not in PROCEDURES:
            raise CampaignError(f"{source}: [procedure] {name!r} is not a procedure (`hil procedures`: "
                                f"{', '.join(PROCEDURES)})")
        runs, seed = data.get("runs", 10), data.get("seed", 1)
        if not isinstance(runs, int) or isinstance(runs, bool) or not 1 <= runs <= 100_000:
            raise CampaignError(f"{source}: [runs] must be an integer 1..100000, got {runs!r}")
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise CampaignError(f"{source}: [seed] must be a non-negative integer, got {seed!r}")
        for key in ("params", "rig", "disperse"):
            if not isinstance(data.get(key, {}), dict):
                raise CampaignError(f"{source}: [{key}] must be a table")
        spec = cls(name, runs, seed, dict(data.get("params", {})), dict(data.get("rig", {})),
                   dict(data.get("disperse", {})), source)
        for key, dist in spec.disperse.items():
            where = f"{source}: [disperse.\"{key}\"]"
            if not (key.startswith("params.") or key.startswith("rig.")):
                raise CampaignError(f"{where} must name params.NAME or rig.TABLE.KEY")
            if not isinstance(dist, dict) or len(dist) != 1 or next(iter(dist)) not in DISTRIBUTIONS:
                raise CampaignError(f"{where} must be one of {{ normal = [mean, sigma] }}, "
                                    f"{{ uniform = [low, high] }}, {{ choice = [...] }}")
            kind, args = next(iter(dist.items()))
            if not isinstance(args, list) or (kind != "choice" and len(args) != 2) or not args:
                raise CampaignError(f"{where} {kind} wants {'a list' if kind == 'choice' else 'two numbers'}")
        try:                                        # every run's values must make a valid run: check the first
            first = spec.draw(0)
            setup(name, spec.params_of(first), spec.rig, spec.rig_values(first), spec.seed)
        except (ParamError, ValueError) as exc:
            raise CampaignError(f"{source}: {exc}") from None
        return spec

    def draw(self, run: int) -> dict[str, Any]:
        """Run `run`'s dispersed values, from its seed alone."""
        rng = np.random.default_rng([self.seed + run, 0x7CA4])
        out: dict[str, Any] = {}
        for key in sorted(self.disperse):
            kind, args = next(iter(self.disperse[key].items()))
            if kind == "normal":
                out[key] = float(rng.normal(args[0], args[1]))
            elif kind == "uniform":
                out[key] = float(rng.uniform(args[0], args[1]))
            else:
                out[key] = args[int(rng.integers(len(args)))]
        return out

    def params_of(self, values: dict[str, Any]) -> dict[str, Any]:
        """The procedure parameters of a run with `values`."""
        return {**self.params, **{k[len("params."):]: v for k, v in values.items() if k.startswith("params.")}}

    def rig_values(self, values: dict[str, Any]) -> dict[str, Any]:
        return {k[len("rig."):]: v for k, v in values.items() if k.startswith("rig.")}


def _tables(cfg: Any) -> dict[str, Any]:
    """A RigConfig as the TOML tables that load it back (tuples as arrays, no unset values)."""
    from dataclasses import fields, is_dataclass

    def conv(v: Any) -> Any:
        if is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in fields(v) if f.name != "source"
                    and getattr(v, f.name) is not None}
        if isinstance(v, (tuple, list)):
            return [conv(x) for x in v]
        return v
    return conv(cfg)


def _set(table: Any, path: list[str], value: Any, key: str) -> None:
    for i, part in enumerate(path):
        last = i == len(path) - 1
        if isinstance(table, list):
            if not part.isdigit() or int(part) >= len(table):
                raise ValueError(f"[disperse.\"{key}\"] {part!r} is not an index of a {len(table)}-item array")
            idx: Any = int(part)
        elif isinstance(table, dict):
            if part not in table:
                raise ValueError(f"[disperse.\"{key}\"] no key {part!r} (known: {', '.join(sorted(table))})")
            idx = part
        else:
            raise ValueError(f"[disperse.\"{key}\"] {part!r}: not a table")
        if last:
            table[idx] = value
        else:
            table = table[idx]


# --- one run ---------------------------------------------------------------------------------------------------


def setup(procedure: str, params: dict[str, Any], rig: dict[str, Any], dispersed: dict[str, Any], seed: int
          ) -> tuple[Any, Any, dict[str, Any]]:
    """The rig config, FSW parameters and resolved procedure parameters of one run: the embedded testbed's set-up
    of the procedure (its initial condition, the FSW booting with control off and, for the attitude-determination
    procedures, from an initial estimate drawn from `seed`, as `hil run --seed` does), then the spec's rig overrides,
    then the run's dispersed rig values. Raises ValueError (ConfigError, ParamError) naming the key."""
    from rig.config import RigConfig
    from rig.em import load_fswparam
    from sessions.embedded import write_setup
    from sessions.procedures import PROCEDURES

    proc = PROCEDURES[procedure]
    p = proc.resolve(params)
    with tempfile.TemporaryDirectory() as tmp:
        rig_file, em_args = write_setup(proc, params, Path(tmp), seed)
        initial = tomllib.loads(rig_file.read_text())
        param = load_fswparam(em_args[em_args.index("--fswparam") + 1])
    initial.pop("camera", None)                       # the loop has no camera: the truth is the simulator's
    table = _tables(RigConfig.from_dict(merge(initial, rig), "campaign [rig]"))
    for key, v in dispersed.items():
        _set(table, key.split("."), v, f"rig.{key}")
    return RigConfig.from_dict(table, "campaign [disperse]"), param, p


def fly(procedure: str, params: dict[str, Any], rig: dict[str, Any], dispersed: dict[str, Any],
        seed: int) -> dict[str, Any]:
    """One run of `procedure` in the in-process loop; its verdict and figures (a row of the campaign table)."""
    from sessions.loop import LoopBus, LoopTestbed
    from sessions.procedures import PROCEDURES
    from sessions.runner import ProcedureContext

    cfg, param, p = setup(procedure, params, rig, dispersed, seed)
    proc = PROCEDURES[procedure]
    bus = LoopBus()
    testbed = LoopTestbed(cfg, param, bus, seed=seed)
    ctx = ProcedureContext(bus, testbed, proc, p)
    wall = time.perf_counter()
    verdict = ctx.execute()
    wall = time.perf_counter() - wall
    t, att, rate = ctx.error_series()
    att = np.abs(att)
    t0 = float(t[0]) if t.size else 0.0
    att_tol, rate_tol = float(p.get("att_tol_deg", 1.0)), float(p.get("rate_tol_deg_s", 0.05))
    return {"verdict": verdict, "checks": ";".join(f"{n}={'pass' if ok else 'fail'}" for n, ok, _ in ctx.checks),
            "abort_reason": ctx.abort_reason or "",
            "attitude_error_deg_final": float(att[-1]) if att.size else math.nan,
            "attitude_error_deg_rms": float(np.sqrt(np.mean(att[att.size // 2:] ** 2))) if att.size else math.nan,
            "rate_error_deg_s_final": float(rate[-1]) if rate.size else math.nan,
            "attitude_converged_s": _or_nan(converged_s(t, att < att_tol, t0)),
            "rate_converged_s": _or_nan(converged_s(t, rate < rate_tol, t0)),
            "duration_s": testbed.now(), "real_time_factor": testbed.now() / max(wall, 1e-9)}


def _or_nan(x: float | None) -> float:
    return math.nan if x is None else float(x)


def run_row(spec: Spec, run: int) -> dict[str, Any]:
    """Run `run` of `spec`: its seed, its values and what it gave."""
    values = spec.draw(run)
    return {"run": run, "seed": spec.seed + run, **values,
            **fly(spec.procedure, spec.params_of(values), spec.rig, spec.rig_values(values), spec.seed + run)}


# --- the campaign --------------------------------------------------------------------------------------------------


def run_campaign(spec: Spec, workers: int | None = None, scheduler: str | None = None,
                 progress: Callable[[], None] = lambda: None) -> list[dict[str, Any]]:
    """Every run of `spec`, in run order: on a Dask cluster (local processes by default), or here (workers 0)."""
    if workers == 0 and scheduler is None:
        rows = []
        for i in range(spec.runs):
            rows.append(run_row(spec, i))
            progress()
        return rows
    import logging

    from dask.distributed import Client, LocalCluster, as_completed

    logging.getLogger("distributed").setLevel(logging.WARNING)     # its INFO lines would drown the progress bar
    cluster = None
    if scheduler is None:
        import os

        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None,
                               silence_logs=logging.CRITICAL)   # a worker's shutdown race is no user's business
    try:
        with Client(scheduler or cluster) as client:
            futures = client.map(run_row, [spec] * spec.runs, range(spec.runs), pure=False)
            rows = []
            for fut in as_completed(futures):
                rows.append(fut.result())
                progress()
    finally:
        if cluster is not None:
            cluster.close()
    return sorted(rows, key=lambda r: r["run"])


def summary(spec: Spec, rows: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    passed = sum(r["verdict"] == "pass" for r in rows)
    lo, hi = _wilson(passed, n)
    figs = {}
    for f in FIGURES:
        x = np.array([r[f] for r in rows], float)
        ok = x[np.isfinite(x)]
        figs[f] = {"median": float(np.median(ok)) if ok.size else None,
                   "p95": float(np.percentile(ok, 95)) if ok.size else None, "finite": int(ok.size)}
    return {"procedure": spec.procedure, "runs": n, "passed": passed, "pass_rate": passed / n if n else None,
            "pass_rate_95": [lo, hi], "verdicts": {v: sum(r["verdict"] == v for r in rows)
                                                   for v in ("pass", "fail", "aborted")},
            "figures": figs, "sensitivity": sensitivity(spec, rows)}


def _wilson(k: int, n: int) -> tuple[float, float]:
    """The 95 % Wilson interval of a pass rate."""
    if n == 0:
        return (0.0, 1.0)
    z, p = 1.959963984540054, k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def sensitivity(spec: Spec, rows: list[dict[str, Any]]) -> dict[str, dict[str, float | None]]:
    """Spearman rank correlation of each figure (and passing) with each dispersed numeric value."""
    from scipy.stats import spearmanr

    out: dict[str, dict[str, float | None]] = {}
    for key in sorted(spec.disperse):
        x = np.array([r[key] for r in rows], dtype=object)
        if not all(isinstance(v, (int, float)) for v in x) or len(rows) < 3:
            continue
        x = x.astype(float)
        out[key] = {}
        for f in (*FIGURES[:5], "pass"):
            y = np.array([r["verdict"] == "pass" if f == "pass" else r[f] for r in rows], float)
            ok = np.isfinite(y)
            if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
                out[key][f] = None
                continue
            out[key][f] = float(spearmanr(x[ok], y[ok]).statistic)
    return out


def write_outputs(spec: Spec, rows: list[dict[str, Any]], out: Path) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    columns = ["run", "seed", *sorted(spec.disperse), "verdict", *FIGURES, "checks", "abort_reason"]
    table = _fresh(out / "campaign.csv")
    with open(table, "x", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        for r in rows:
            w.writerow({c: r.get(c, "") for c in columns})
    summ = summary(spec, rows)
    meta = {"spec": {"procedure": spec.procedure, "runs": spec.runs, "seed": spec.seed, "params": spec.params,
                     "rig": spec.rig, "disperse": spec.disperse, "source": spec.source},
            "table": table.name, "summary": summ}
    with open(_fresh(out / "campaign.json"), "x") as f:
        json.dump(meta, f, indent=1)
    _plots(spec, rows, summ, out)
    return {"table": str(table), **summ}


def _fresh(path: Path) -> Path:
    """`path`, or its first free numbered sibling (`name-1.csv`, ...): results are never overwritten."""
    return unused_path(path.parent, lambda n: f"{path.stem}-{n}{path.suffix}" if n else path.name)


def _plots(spec: Spec, rows: list[dict[str, Any]], summ: dict[str, Any], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2))
    v = summ["verdicts"]
    ax.bar(list(v), list(v.values()), color=["tab:green", "tab:red", "tab:orange"])
    lo, hi = summ["pass_rate_95"]
    ax.set(title=f"{spec.procedure}: pass rate {summ['pass_rate']:.0%} (95 %: {lo:.0%}-{hi:.0%})", ylabel="runs")
    fig.tight_layout()
    fig.savefig(_fresh(out / "verdicts.png"), dpi=90)
    plt.close(fig)
    figs = FIGURES[:5]
    fig, axes = plt.subplots(1, len(figs), figsize=(3.2 * len(figs), 3))
    for ax, f in zip(axes, figs):
        x = np.array([r[f] for r in rows], float)
        ax.hist(x[np.isfinite(x)], bins=20)
        ax.set(title=f.replace("_", " "), ylabel="runs")
    fig.tight_layout()
    fig.savefig(_fresh(out / "distributions.png"), dpi=90)
    plt.close(fig)
    sens = summ["sensitivity"]
    if sens:
        keys = list(sens)
        cols = list(next(iter(sens.values())))
        grid = np.array([[np.nan if sens[k][c] is None else sens[k][c] for c in cols] for k in keys])
        fig, ax = plt.subplots(figsize=(1.3 * len(cols) + 3, 0.5 * len(keys) + 1.5))
        im = ax.imshow(grid, cmap="coolwarm", vmin=-1, vmax=1, aspect="auto")
        ax.set_xticks(range(len(cols)), [c.replace("_", " ") for c in cols], rotation=30, ha="right")
        ax.set_yticks(range(len(keys)), keys)
        for (i, j), val in np.ndenumerate(grid):
            if np.isfinite(val):
                ax.text(j, i, f"{val:.2f}", ha="center", va="center", fontsize=8)
        fig.colorbar(im, label="Spearman rank correlation")
        ax.set_title("Sensitivity of each figure to each dispersed value")
        fig.tight_layout()
        fig.savefig(_fresh(out / "sensitivity.png"), dpi=90)
        plt.close(fig)


def read_row(table: Path, run: int) -> Iterator[dict[str, str]]:
    """Row `run` of a campaign table, as written."""
    with open(table, newline="") as f:
        for row in csv.DictReader(f):
            if row.get("run") == str(run):
                yield row
