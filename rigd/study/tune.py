"""`rigd tune --config STUDY.toml --controller KIND`: a law's gains by optuna (seeded TPE) on
the study's rows, the plants of its random variations (robust tuning: one cost over the set),
with the cost and the constraints written in the study file:

    [tune]
    trials = 40
    seed = 7
    cost = { ss_erms = 1.0, u_norm2 = 0.001 }   # per run: sum of weight x metric (a metric
    aggregate = "mean"                          # without a tank sums the tanks); then mean|max
    limits = { u_max = 11.5 }                   # each tank's figure <= the limit, every run
    allow_trips = false                         # a run ending on a safety trip is infeasible
    holdout = { samples = 32, seed = 99 }       # plants the search never sees
    [tune.space.ablsmc]
    C = { low = 5.0, high = 120.0 }             # log-uniform unless log = false
    dydu = { choices = ["G", "G_Ts"] }

The baseline is the base config's gains of KIND (Table 2 unless the base file changes them),
run on the same plants; the report puts the best gains beside it, with both costs on the
tuning set and on the held-out set, and writes the best as a [controller] TOML snippet.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationError, model_validator

from rigd.control.params import Params

from . import plan
from .spec import METRICS, toml_value


class Range(Params):
    low: float | None = None
    high: float | None = None
    log: bool = True
    choices: list[Any] | None = Field(None, min_length=1)

    @model_validator(mode="after")
    def _form(self) -> "Range":
        if self.choices is None:
            if self.low is None or self.high is None or not self.low < self.high:
                raise ValueError("a range is { low, high } with low < high, or { choices }")
            if self.log and self.low <= 0.0:
                raise ValueError("a log-uniform range needs low > 0 (or log = false)")
        return self

    def at_bound(self, v: Any) -> str:
        """"low" or "high" where v lies within 1 % of the searched range's end (in log space
        for a log range): the optimum may lie outside it; "" otherwise."""
        if self.choices is not None or not isinstance(v, (int, float)):
            return ""
        f = math.log if self.log else float
        lo, hi, x = f(self.low), f(self.high), f(max(self.low, min(self.high, v)))
        return "low" if x - lo <= 0.01 * (hi - lo) else "high" if hi - x <= 0.01 * (hi - lo) \
            else ""

    def holds(self, v: Any) -> bool:
        if self.choices is not None:
            return v in self.choices
        return isinstance(v, (int, float)) and self.low <= v <= self.high


class Holdout(Params):
    samples: int = Field(ge=1)
    seed: int = Field(ge=0)


def _metric(key: str) -> str:
    tank, _, m = key.rpartition(".")
    if m not in METRICS or (tank and tank not in ("tank1", "tank2")):
        raise ValueError(f"{key!r}: a metric is one of {', '.join(METRICS)}, alone (summed "
                         f"over the tanks) or as tank1.<metric> / tank2.<metric>")
    return key


class TuneSpec(Params):
    trials: int = Field(40, ge=1)
    seed: int = Field(0, ge=0)
    batch: int = Field(1, ge=1, description="trials asked at once (TPE's constant liar)")
    cost: dict[str, float] = Field(min_length=1)
    aggregate: Literal["mean", "max"] = "mean"
    limits: dict[str, float] = Field(default_factory=dict)
    allow_trips: bool = False
    holdout: Holdout | None = None
    space: dict[str, dict[str, Range]] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _metrics(self) -> "TuneSpec":
        for k in (*self.cost, *self.limits):
            _metric(k)
        return self


def _values(rec: dict[str, Any], key: str, n: int) -> list[float]:
    if "." in key:
        return [rec[key]]
    return [rec[f"tank{i}.{key}"] for i in range(1, n + 1)]


def evaluate(spec: TuneSpec, records: list[dict[str, Any]], n: int) -> dict[str, Any]:
    """A gain set's cost over its runs and its constraint violations (<= 0: feasible);
    complete = False when a run failed or gave a non-finite figure."""
    costs, trips, excess = [], 0, -math.inf
    for rec in records:
        if rec["status"] != "ok":
            return {"complete": False, "cost": math.nan, "error": rec["error"]}
        c = sum(w * sum(_values(rec, k, n)) for k, w in spec.cost.items())
        if not math.isfinite(c):
            return {"complete": False, "cost": math.nan, "error": "a non-finite figure"}
        costs.append(c)
        trips += rec["exit_code"] != 0
        for k, lim in spec.limits.items():
            excess = max(excess, *(v - lim for v in _values(rec, k, n)))
    cost = sum(costs) / len(costs) if spec.aggregate == "mean" else max(costs)
    violations = [excess if spec.limits else -1.0, -1.0 if spec.allow_trips else trips - 0.5]
    return {"complete": True, "cost": cost, "trips": trips, "excess": excess,
            "violations": violations, "feasible": all(v <= 0 for v in violations)}


CONSTRAINTS = ("limits", "trips")  # evaluate()'s violations, in order


class Tuner:
    """The search: optuna's TPE seeded, each trial's gains run on every row by the pool."""

    def __init__(self, study: plan.Study, kind: str, spec: TuneSpec, pool, bar) -> None:
        self.study, self.kind, self.spec, self.pool, self.bar = study, kind, spec, pool, bar
        self.n = study.base.rig.tanks
        self.space = spec.space[kind]

    def sets(self, gains: dict[str, Any]) -> list[str]:
        return [f"controller.kind={toml_value(self.kind)}",
                *(f"controller.{self.kind}.{g}={toml_value(v)}" for g, v in gains.items())]

    def run(self, rows: list[plan.Row], gain_sets: list[dict[str, Any]]) -> list[dict]:
        """Each gain set on every row; per gain set, its evaluation."""
        from .worker import run_row

        tasks, key = [], 0
        for gains in gain_sets:
            extra = tuple(self.sets(gains))
            for r in rows:
                tasks.append((key, (self.study.base_text, str(self.study.base_path),
                                    (*r.sets, *extra), None)))
                key += 1
        out: dict[int, dict] = {}
        for k, rec in self.pool.run(run_row, tasks):
            out[k] = rec
            self.bar.update(1)
        m = len(rows)
        return [evaluate(self.spec, [out[i * m + j] for j in range(m)], self.n)
                for i in range(len(gain_sets))]

    def search(self, rows: list[plan.Row], baseline: dict[str, Any], base_eval: dict
               ) -> tuple[Any, list[dict[str, Any]]]:
        import optuna
        from optuna.distributions import CategoricalDistribution, FloatDistribution
        from optuna.trial import TrialState, create_trial

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        sp = self.spec
        dists = {g: CategoricalDistribution(r.choices) if r.choices is not None else
                 FloatDistribution(r.low, r.high, log=r.log) for g, r in self.space.items()}
        sampler = optuna.samplers.TPESampler(  # constraints: Trial.set_constraint (optuna 5)
            seed=sp.seed, multivariate=True, n_startup_trials=min(10, max(1, sp.trials // 4)))
        st = optuna.create_study(direction="minimize", sampler=sampler)
        if base_eval["complete"] and all(self.space[g].holds(v) for g, v in baseline.items()):
            st.add_trial(create_trial(params=baseline, distributions=dists,
                                      value=base_eval["cost"], user_attrs={"baseline": True},
                                      constraints=dict(zip(CONSTRAINTS,
                                                           base_eval["violations"]))))
        log: list[dict[str, Any]] = []
        left = sp.trials
        while left > 0:
            trials = [st.ask(dists) for _ in range(min(sp.batch, left))]
            left -= len(trials)
            for trial, ev in zip(trials, self.run(rows, [t.params for t in trials])):
                log.append({"trial": trial.number, **trial.params, **ev})
                if not ev["complete"]:
                    st.tell(trial, state=TrialState.FAIL)
                    continue
                for name, v in zip(CONSTRAINTS, ev["violations"]):
                    trial.set_constraint(name, v)
                st.tell(trial, ev["cost"])
        return st, log


def _render(r: dict[str, Any]) -> str:
    sp: TuneSpec = r["spec"]
    cost = " + ".join(f"{w:g} {k}" for k, w in sp.cost.items())
    lines = [f"# rigd tune: {r['kind']} on `{r['study']}`", "",
             f"{sp.trials} trials of optuna's TPE (seed {sp.seed}), each on {r['rows']} runs "
             f"(the study's rows); cost per run = {cost} (a metric without a tank sums the "
             f"tanks), {sp.aggregate} over the runs; constraints: "
             + (", ".join(f"{k} <= {v:g}" for k, v in sp.limits.items()) or "none")
             + ("" if sp.allow_trips else ", no safety trip") + f". {r['how']}.", "",
             f"| gain | {r['base_label']} | best (trial {r['best']['trial']}) |", "|---|---|---|"]
    edge = []
    for g, rng in r["space"].items():
        end = rng.at_bound(r["best"][g])
        mark = f" (at the {end} bound)" if end else ""
        edge += [f"{g} = {_show(r['best'][g])} at the {end} bound of [{_show(rng.low)}, "
                 f"{_show(rng.high)}]"] if end else []
        lines.append(f"| {g} | {_show(r['baseline'][g])} | {_show(r['best'][g])}{mark} |")
    if edge:
        lines += ["", "**At a search bound**: " + "; ".join(edge) + ": the best value may "
                  "lie outside the range searched; widen it in [tune.space] and tune again."]
    lines += ["", f"| plants | {r['base_label']} cost | best cost | change |",
              "|---|---|---|---|"]
    for label, key in (("tuning set", "tuning"), ("held-out set", "holdout")):
        if key in r["sets"]:
            b, t = r["sets"][key]
            lines.append(f"| {label}: {r['sets_desc'][key]} | {b:.6g} | {t:.6g} | "
                         f"{100 * (t - b) / b:+.1f} % |")
    infeasible = sum(1 for x in r["log"] if not x.get("feasible", False))
    lines += ["", f"{infeasible} of {len(r['log'])} trials failed or broke a constraint.", "",
              "```toml", r["snippet"].rstrip("\n"), "```", ""]
    return "\n".join(lines)


def _show(v: Any) -> str:
    return f"{v:.5g}" if isinstance(v, float) else str(v)


def snippet(kind: str, gains: dict[str, Any], note: str) -> str:
    lines = [f"# {note}", "[controller]", f"kind = {toml_value(kind)}", "",
             f"[controller.{kind}]"]
    lines += [f"{g} = {toml_value(v)}" for g, v in gains.items()]
    return "\n".join(lines) + "\n"


def without_law_grid(study: plan.Study) -> plan.Study:
    """The study with its grid over controller.kind left out: --controller names the one law
    tuned, on the plants the study's other axes and samples give."""
    spec = study.spec.model_copy(update={"grid": [a for a in study.spec.grid
                                                  if a.label != "controller.kind"]})
    other = plan.Study(study.path, spec, study.base_path, study.base_text, study.base)
    other.rows = plan._rows(other)
    return other


def holdout_rows(study: plan.Study, h: Holdout) -> list[plan.Row]:
    """The study's rows for other plants: the same variations, another seed and count."""
    spec = study.spec.model_copy(update={"random": study.spec.random.model_copy(
        update={"samples": h.samples, "seed": h.seed})})
    other = plan.Study(study.path, spec, study.base_path, study.base_text, study.base)
    return plan._rows(other)


def main(args) -> int:
    from ..errors import EXIT_INTERRUPTED

    try:
        return _main(args)
    except KeyboardInterrupt:  # before the search began (e.g. checking the study's rows)
        print("rigd tune: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _main(args) -> int:
    from ..control import controllers
    from ..errors import EXIT_INTERRUPTED, EXIT_OK
    from .executors import AddressError, SchedulerError, executor
    from .runner import on_sigterm_interrupt, progress_bar
    from .store import write_atomic

    kind = args.controller
    try:
        study = plan.load(args.config)
        if kind not in controllers.tracking():
            raise plan.StudyError(f"--controller {kind}: not a closed-loop law; known: "
                                  f"{', '.join(controllers.tracking())}")
        if any(a.label == "controller.kind" for a in study.spec.grid):
            study = without_law_grid(study)
            print(f"rigd tune: {study.path}: its grid over controller.kind is left out: "
                  f"{kind} is tuned on the same plants", file=sys.stderr)
        if study.spec.tune is None:
            raise plan.StudyError(f"{study.path}: no [tune] section (docs/studies.md)")
        try:
            spec = TuneSpec.model_validate(study.spec.tune)
        except ValidationError as exc:
            from ..config.messages import format_validation

            raise plan.StudyError(format_validation(exc, f"{study.path} [tune]",
                                                    study.spec.tune)) from None
        if args.trials is not None:
            spec = spec.model_copy(update={"trials": max(1, args.trials)})
        if kind not in spec.space:
            gains = ", ".join(controllers.law(kind).params.model_fields)
            raise plan.StudyError(f"{study.path}: no [tune.space.{kind}] (the gains to search, "
                                  f"e.g. C = {{ low = 1.0, high = 100.0 }}; {kind}'s gains: "
                                  f"{gains})")
        law = controllers.law(kind)
        unknown = [g for g in spec.space[kind] if g not in law.params.model_fields and
                   g not in {f.alias for f in law.params.model_fields.values()}]
        if unknown:
            raise plan.StudyError(f"{study.path}: tune.space.{kind}: {unknown[0]!r} is not a "
                                  f"gain of {kind} ({', '.join(law.params.model_fields)})")
        pool = executor(args.scheduler, args.jobs)
    except (plan.StudyError, AddressError, SchedulerError) as exc:
        print(f"rigd tune: {exc}", file=sys.stderr)
        return exc.exit_code
    out = Path(args.out) if args.out else Path("studies") / f"{study.name}-tune-{kind}"
    out.mkdir(parents=True, exist_ok=True)
    base_gains = study.config(study.rows[0], (f"controller.kind={toml_value(kind)}",)
                              ).controller.gains().model_dump(by_alias=True)
    baseline = {g: base_gains[g] for g in spec.space[kind]}
    default = law.params().model_dump(by_alias=True)
    base_label = law.defaults if all(default[g] == v for g, v in baseline.items()) else \
        "base config"
    hold = holdout_rows(study, spec.holdout) if spec.holdout else []
    m = len(study.rows)
    total = m * (1 + spec.trials) + 2 * len(hold)
    print(f"rigd tune: {kind} on {m} runs per trial, {spec.trials} trials, {total} runs on "
          f"{pool.describe()}; results in {out}", file=sys.stderr, flush=True)
    bar = progress_bar(total, 0, not args.no_progress, "rigd tune")
    tuner = Tuner(study, kind, spec, pool, bar)
    t0 = time.perf_counter()
    old = on_sigterm_interrupt()
    try:
        (base_eval,) = tuner.run(study.rows, [baseline])
        st, log = tuner.search(study.rows, baseline, base_eval)
        feasible = [x for x in log if x.get("feasible")]
        if not feasible:
            pool.close()
            bar.close()
            print(f"rigd tune: no trial met the constraints (baseline: {base_eval}); widen "
                  f"[tune.space.{kind}] or the limits", file=sys.stderr)
            return 1
        best_row = min(feasible, key=lambda x: x["cost"])
        best = {g: best_row[g] for g in spec.space[kind]}
        sets = {"tuning": (base_eval["cost"], best_row["cost"])}
        desc = {"tuning": f"{m} runs" + (f" (random seed {study.spec.random.seed})"
                                         if study.spec.random.samples else "")}
        if hold:
            hb, ht = tuner.run(hold, [baseline, best])
            sets["holdout"] = (hb["cost"], ht["cost"])
            desc["holdout"] = f"{len(hold)} runs (random seed {spec.holdout.seed})"
    except KeyboardInterrupt:
        pool.close(cancel=True)
        bar.close()
        print("rigd tune: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, old)
    bar.close()
    pool.close()
    note = (f"rigd tune --config {study.path} --controller {kind}: trial {best_row['trial']}, "
            f"cost {best_row['cost']:.6g} ({base_label}: {base_eval['cost']:.6g})")
    snip = snippet(kind, best, note)
    write_atomic(out / f"tuned-{kind}.toml", snip)
    from . import table

    cols = {k: [x.get(k) for x in log] for k in dict.fromkeys(k for x in log for k in x)
            if k != "violations"}
    table.write(cols, out, stem="trials")
    text = _render({"spec": spec, "kind": kind, "study": study.path, "rows": m,
                    "how": f"{pool.describe()}, {time.perf_counter() - t0:.0f} s",
                    "base_label": base_label, "baseline": baseline,
                    "best": {**best, "trial": best_row["trial"]}, "space": spec.space[kind],
                    "sets": sets, "sets_desc": desc, "log": log, "snippet": snip})
    write_atomic(out / "TUNE.md", text)
    print(text)
    return EXIT_OK
