"""YAML identification jobs: datasets, structures to try, solver, model selection.

A job file (paths relative to it)::

    name: paper_table1
    datasets:
      estimation: [data/a.csv]          # or {experiment: {config: ..., plant: ...}} / {synthetic: {...}}
      validation: [data/b.csv]          # optional
    structures:
      - {name: m4, n: 2, m: 2, input: v2, zero: true}
      - {name: m5, n: 2, m: 3, bounds: {p2: [-1, 1]}, fixed: {}, start: {}}
      - {name: net, structure: network, free: [...], fixed: {}, bounds: {}, start: {},
         initial_state: zero}            # the gray-box thermal network (see .network_job)
    solver: lm                          # lm | gn | ipopt
    initial_state: steady               # zero | steady | estimate
    ambient_c: estimate                 # or a number (C)
    solver_options: {max_iterations: 200, gtol: 1.0e-12, xtol: 1.0e-10, ftol: 1.0e-12, ipopt_tol: 1.0e-10,
                     jit: false}
    selection: {rule: simplest, within_percent: 5, metric: auto}
    plots: true
    resample: auto                      # auto | none | linear | zoh (uneven sampling)
    split_at_gaps: false                # cut records at gaps of more than 3 steps
    search: {max_delay: auto, split: 0.5, orders: [1, 2, 3, 4], inputs: [v, v2], zero: [0, 1, 2, 3],
             m: [1, 2], poles: [free, real], same_row: true, fractional: true}
                                        # instead of 'structures': the automatic structure search
                                        # (zero: numbers of zeros, or false / true for none / all)

Every key is checked by :class:`~thermo_casadi.config.ConfigReader`: unknown
keys are errors with a "did you mean" hint, and values are reported with file,
key and what is allowed.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from ..config import ConfigReader, check_number
from ..dataset import Dataset, read_dataset, write_dataset
from ..errors import ConfigError, IdentificationError
from ..model import Structure, load_model, structure_from_reader
from ..model.io import STRUCTURE_KEYS
from ..packaged import resolve_config
from ..safepath import plain_name
from .data import check_records
from .fit import SOLVERS, FitOptions, fit_retrying
from .functions import INITIAL_STATES
from .network_fit import NetworkFitResult, fit_network
from .network_job import NetworkModelSpec, bound_value, is_network_entry, network_entry
from .records import starts_at_rest
from .report import comparison_table, write_outputs
from .result import IdentificationResult
from .search import SearchSpace
from .search_run import RESAMPLE_CHOICES, prepare_records, run_search
from .synthetic import ClosedLoopSettings, closed_loop_dataset

JOB_KEYS = (
    "name",
    "datasets",
    "structures",
    "solver",
    "initial_state",
    "ambient_c",
    "solver_options",
    "selection",
    "plots",
    "resample",
    "split_at_gaps",
    "search",
)
SEARCH_KEYS = ("orders", "inputs", "zero", "m", "poles", "max_delay", "same_row", "fractional", "split")
DATASET_KEYS = ("estimation", "validation")
MODEL_SPEC_KEYS = ("name", *STRUCTURE_KEYS, "fixed", "bounds", "start")
SOLVER_OPTION_KEYS = ("max_iterations", "gtol", "xtol", "ftol", "ipopt_tol", "jit")
SELECTION_KEYS = ("rule", "within_percent", "metric")
SELECTION_RULES = ("lowest", "simplest")
SELECTION_METRICS = ("auto", "validation", "estimation")
SYNTHETIC_KEYS = ("plant", "write", *(f.name for f in fields(ClosedLoopSettings) if f.repr))
#: Old ``synthetic:`` keys, read under the new name with a warning (``docs/file-formats.md``).
RENAMED_SYNTHETIC_KEYS = {"v_max": "v_max_v"}
EXPERIMENT_KEYS = ("config", "plant", "noise_std_c", "seed", "write")
DATASET_SOURCES = ("experiment", "synthetic")
ENTRY_KINDS = "{name, n, m, input, zero} or {name, structure: network}"
#: Statuses (see :mod:`.diagnose`) that keep a model from being selected while another one is usable.
NEVER_SELECTED = ("unstable", "at_bound", "unidentifiable")


@dataclass(frozen=True)
class ModelSpec:
    """One structure to try, with its own fixed values, bounds and start.

    Attributes
    ----------
    name
        Label in tables and file names.
    structure
        The structure.
    fixed, bounds, start
        Per-model additions to the job's :class:`~thermo_casadi.identify.FitOptions`.
    """

    name: str
    structure: Structure
    fixed: dict[str, float] = field(default_factory=dict)
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    start: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Selection:
    """How the model is chosen.

    Attributes
    ----------
    rule
        ``"lowest"``: lowest ISE; ``"simplest"``: fewest estimated parameters
        among the models within ``within_percent`` of the lowest ISE (the
        paper's reasoning for model 4).
    within_percent
        Tolerance of the ``simplest`` rule.
    metric
        ``"validation"`` ISE, ``"estimation"`` ISE, or ``"auto"`` (validation when given).
    """

    rule: str = "simplest"
    within_percent: float = 5.0
    metric: str = "auto"


@dataclass(frozen=True)
class Job:
    """A parsed identification job.

    Attributes
    ----------
    name
        Job name (default: the file's stem).
    estimation, validation
        Datasets.
    models
        Structures to fit: Hammerstein (:class:`ModelSpec`) or thermal network
        (:class:`~thermo_casadi.identify.network_job.NetworkModelSpec`).
    options
        Fit options shared by all models.
    selection
        Model selection rule.
    plots
        Whether to write PNGs.
    source
        The job file, if any.
    generated
        Synthetic datasets to write next to the results: ``(file name, dataset)``.
    search
        The structure search to run instead of ``models`` (``None``: fit ``models``).
    split
        Search without validation datasets: the estimation fraction of each record.
    initial_state
        ``auto`` when the job asked for it (the search resolves it per record).
    """

    name: str
    estimation: tuple[Dataset, ...]
    validation: tuple[Dataset, ...]
    models: tuple[ModelSpec | NetworkModelSpec, ...]
    options: FitOptions
    selection: Selection = Selection()
    plots: bool = True
    source: Path | None = None
    generated: tuple[tuple[str, Dataset], ...] = ()
    search: SearchSpace | None = None
    split: float | None = None
    initial_state: str = ""


@dataclass(frozen=True)
class JobResult:
    """Results of :func:`run_job`: every model, the selected one, what was written.

    Attributes
    ----------
    results
        One :class:`~thermo_casadi.identify.IdentificationResult` (or, for a network,
        :class:`~thermo_casadi.identify.network_fit.NetworkFitResult`) per model, in job order.
    selected
        Name of the selected model.
    table
        The printed comparison table.
    written
        Paths written, by kind.
    """

    results: tuple[IdentificationResult | NetworkFitResult, ...]
    selected: str
    table: str
    written: dict[str, Any]


def load_job(path: str | Path) -> Job:
    """Read and validate a job file.

    Raises
    ------
    ConfigError
        Naming file, key, value and what is allowed (datasets are read too,
        so a missing file or column is reported here).
    """
    path = resolve_config(path, "identify")
    reader = ConfigReader.from_file(path)
    reader.check_keys(JOB_KEYS, required=("datasets",))
    if not reader.has("structures") and not reader.has("search"):
        raise ConfigError(f"{path}: give 'structures' (a list to fit) or 'search' (the automatic search)")
    ds = reader.section("datasets")
    ds.check_keys(DATASET_KEYS, required=("estimation",))
    generated: list[tuple[str, Dataset]] = []
    estimation = _datasets(ds, "estimation", generated)
    validation = _datasets(ds, "validation", generated) if ds.has("validation") else ()
    if not estimation:
        raise ConfigError(f"{ds.where('estimation')}: empty list; give at least one dataset")
    method = reader.choice("resample", RESAMPLE_CHOICES, "auto")
    gaps = reader.boolean("split_at_gaps", False)
    models = _models(reader) if reader.has("structures") else ()
    space, split = _search(reader) if reader.has("search") else (None, None)
    auto = reader.raw("initial_state", "steady") == "auto"
    if auto:  # settled from the records below, once they are checked
        reader = ConfigReader({**reader.data, "initial_state": "steady"}, reader.source, reader.prefix)
    options = job_options(reader)
    if options.solver != "lm" and any(isinstance(m, NetworkModelSpec) for m in models):
        raise reader.error(
            "solver",
            options.solver,
            "lm for a job with a 'structure: network' entry "
            "(the network is fitted by Levenberg-Marquardt only)",
        )
    sel = reader.section("selection", {})
    sel.check_keys(SELECTION_KEYS)
    selection = Selection(
        rule=sel.choice("rule", SELECTION_RULES, "simplest"),
        within_percent=sel.number("within_percent", 5.0, minimum=0.0),
        metric=sel.choice("metric", SELECTION_METRICS, "auto"),
    )
    # the file's keys first (its name becomes a folder), then the data: the same data errors as in
    # the search and --structure
    name = plain_name(reader.string("name", path.stem), reader.where("name"))
    check_records(estimation + validation)
    estimation = prepare_records(estimation, method, gaps).records
    validation = prepare_records(validation, method, gaps).records if validation else ()
    check_records(estimation + validation)
    if auto:
        at_rest = all(starts_at_rest(d.temperature_c) for d in estimation)
        options = options.replace(initial_state="steady" if at_rest else "estimate")
    return Job(
        name=name,
        estimation=estimation,
        validation=validation,
        models=models,
        options=options,
        selection=selection,
        plots=reader.boolean("plots", True),
        source=path,
        generated=tuple(generated),
        search=space,
        split=split,
        initial_state="auto" if auto else "",
    )


def job_options(reader: ConfigReader) -> FitOptions:
    """The shared :class:`FitOptions` from a job's top level."""
    so = reader.section("solver_options", {})
    so.check_keys(SOLVER_OPTION_KEYS)
    return FitOptions(
        initial_state=reader.choice("initial_state", INITIAL_STATES, "steady"),
        ambient_c=parse_ambient(reader.raw("ambient_c", "estimate"), reader.where("ambient_c")),
        solver=reader.choice("solver", SOLVERS, "lm"),
        max_iterations=so.integer("max_iterations", 200, minimum=1),
        gtol=so.number("gtol", 1e-12, minimum=0.0),
        xtol=so.number("xtol", 1e-10, minimum=0.0),
        ftol=so.number("ftol", 1e-12, minimum=0.0),
        ipopt_tol=so.number("ipopt_tol", 1e-10, minimum=0.0, exclusive_minimum=True),
        jit=so.boolean("jit", False),
    )


def parse_ambient(value: Any, where: str) -> float | None:
    """``"estimate"`` -> ``None``; a number -> that baseline in C."""
    if value == "estimate":
        return None
    if isinstance(value, str):
        raise ConfigError(f"{where} = {value!r}: expected 'estimate' or a number (C)")
    value = check_number(value, where)
    if value < -273.15:
        raise ConfigError(f"{where} = {value!r}: expected a baseline in C above absolute zero (-273.15)")
    return value


def select_model(results: Sequence[IdentificationResult | NetworkFitResult], selection: Selection) -> str:
    """Name of the model chosen by ``selection`` (see :class:`Selection`).

    Models flagged ``unstable``, ``at_bound`` or ``unidentifiable`` are left
    out (unless every model is flagged).
    """
    use_val = selection.metric == "validation" or (
        selection.metric == "auto" and all(r.validation for r in results)
    )
    if selection.metric == "validation" and not all(r.validation for r in results):
        raise ConfigError("selection.metric = 'validation' but the job has no validation datasets")
    # a flagged model (unstable, on a bound, undetermined) is never chosen while another one is usable
    results = [r for r in results if r.status not in NEVER_SELECTED] or list(results)
    score = {r.name: (r.validation_ise if use_val else r.ise) for r in results}
    best = min(score.values())
    if selection.rule == "lowest":
        return min(results, key=lambda r: score[r.name]).name
    close = [r for r in results if score[r.name] <= best * (1 + selection.within_percent / 100)]
    return min(close, key=lambda r: (r.n_free, score[r.name])).name


def run_job(
    job: Job,
    out_dir: str | Path | None = None,
    verbose: bool = False,
    progress: Callable[[str], None] | None = None,
) -> JobResult:
    """Fit every model of ``job``, select one, and write the outputs.

    Parameters
    ----------
    job
        From :func:`load_job` (or built in code).
    out_dir
        Output folder (default ``out/identify/<job name>``).
    verbose
        Print each solver's iteration log.
    progress
        Called with each model's name before it is fitted (see :mod:`.progress`).
    """
    out = Path(out_dir) if out_dir is not None else Path("out") / "identify" / job.name
    if job.search is not None:
        return _run_search_job(job, out, verbose, progress)
    t0 = time.perf_counter()
    results = []
    for spec in job.models:
        if progress is not None:
            progress(spec.name)
        if isinstance(spec, NetworkModelSpec):
            results.append(_fit_network_spec(spec, job, results, verbose))
            continue
        opt = job.options.replace(fixed=spec.fixed, bounds=spec.bounds, start=spec.start, verbose=verbose)
        if verbose:
            print(f"{spec.name}: {spec.structure.label()} ({opt.solver})")
        # a fit stopped by the iteration limit is retried from its end point (as in the search)
        result, _ = fit_retrying(
            spec.structure, job.estimation, opt, validation=job.validation, name=spec.name
        )
        results.append(result)
    selected = select_model(results, job.selection)
    data_written = [str(write_dataset(d, out / "data" / fname)) for fname, d in job.generated]
    extra = {
        "job": {"name": job.name, "file": job.source, "selection": vars(job.selection)},
        "datasets": {
            "estimation": [d.label if d.path else d.meta.get("name", "<synthetic>") for d in job.estimation],
            "validation": [d.label if d.path else d.meta.get("name", "<synthetic>") for d in job.validation],
            "generated": data_written,
        },
        "total_wall_s": time.perf_counter() - t0,
    }
    written = write_outputs(results, selected, out, extra, plots=job.plots)
    written["data"] = data_written
    return JobResult(tuple(results), selected, comparison_table(results, selected), written)


def _fit_network_spec(
    spec: NetworkModelSpec,
    job: Job,
    earlier: Sequence[IdentificationResult | NetworkFitResult],
    verbose: bool,
) -> NetworkFitResult:
    """Fit one network entry; a power model fitted earlier in the job seeds the start (nlgreyest's
    habit of starting a gray box from a simpler fit)."""
    opt = job.options
    at_rest = all(starts_at_rest(d.temperature_c) for d in job.estimation)
    network = spec.resolved(opt.initial_state, at_rest, opt.ambient_c, opt.max_iterations)
    power = next(
        (
            r.model
            for r in earlier
            if isinstance(r, IdentificationResult) and r.structure.input == "power" and r.structure.m == 1
        ),
        None,
    )
    if verbose:
        print(f"{spec.name}: two-node network, free {', '.join(network.free)} (lm)")
    try:
        return fit_network(
            job.estimation,
            network,
            validation=job.validation,
            start_model=power,
            name=spec.name,
            verbose=verbose,
        )
    except IdentificationError as exc:
        raise IdentificationError(f"{spec.name}: {exc}") from None


def _run_search_job(
    job: Job, out: Path, verbose: bool, progress: Callable[[str], None] | None = None
) -> JobResult:
    mode = job.initial_state or job.options.initial_state
    extra = {"job": {"name": job.name, "file": job.source}}
    result, written = run_search(
        job.estimation,
        job.validation,
        job.split,
        job.search,
        job.options,
        mode,
        out,
        job.plots,
        extra,
        verbose,
        progress,
    )
    chosen = result.selected.name if result.selected else ""
    return JobResult(tuple(r.result for r in result.rows), chosen, result.table(), written)


# -- parsing helpers -------------------------------------------------------------------
def _search(reader: ConfigReader) -> tuple[SearchSpace, float | None]:
    sec = reader.section("search", {})
    sec.check_keys(SEARCH_KEYS)
    default = SearchSpace()

    def listed(key: str, default_value: tuple) -> tuple:
        value = sec.raw(key, list(default_value))
        if not isinstance(value, list) or not value:
            raise sec.error(key, value, "a non-empty list")
        return tuple(value)

    raw_delay = sec.raw("max_delay", "auto")
    max_delay = None if raw_delay == "auto" else sec.integer("max_delay", minimum=0)
    split = sec.number("split", minimum=0.1) if sec.has("split") else None
    if split is not None and split > 0.9:
        raise sec.error("split", split, "a fraction between 0.1 and 0.9")
    try:
        space = SearchSpace(
            orders=listed("orders", default.orders),
            inputs=listed("inputs", default.inputs),
            zeros=listed("zero", default.zeros),
            m=listed("m", default.m),
            poles=listed("poles", default.poles),
            max_delay=max_delay,
            same_row=sec.boolean("same_row", default.same_row),
            fractional=sec.boolean("fractional", default.fractional),
        )
    except IdentificationError as exc:
        raise ConfigError(f"{sec.where()}: {exc}") from None
    return space, split


def _datasets(reader: ConfigReader, key: str, generated: list) -> tuple[Dataset, ...]:
    items = reader.raw(key)
    if not isinstance(items, list):
        raise reader.error(key, items, "a list of dataset CSV paths or {synthetic: {...}} entries")
    out = []
    for i, item in enumerate(items):
        where = f"{key}[{i}]"
        if isinstance(item, str):
            p = Path(item).expanduser()
            try:
                out.append(read_dataset(p if p.is_absolute() else reader.base_dir / p))
            except ConfigError as exc:
                raise ConfigError(f"{reader.where(where)} = {item!r}: {exc}") from None
        elif isinstance(item, dict):
            sub = ConfigReader(item, reader.source, f"{reader.prefix}.{where}")
            sub.check_keys(DATASET_SOURCES)
            if len(item) != 1:
                raise reader.error(where, item, f"one of {{{'|'.join(DATASET_SOURCES)}: {{...}}}}")
            kind = next(iter(item))
            make = _synthetic if kind == "synthetic" else _experiment
            d, fname = make(sub.section(kind), f"{key}_{i + 1}.csv")
            out.append(d)
            generated.append((fname, d))
        else:
            raise reader.error(where, item, "a CSV path or a {synthetic: {...}} mapping")
    return tuple(out)


def _synthetic(reader: ConfigReader, default_name: str) -> tuple[Dataset, str]:
    reader = reader.renamed(RENAMED_SYNTHETIC_KEYS)
    reader.check_keys(SYNTHETIC_KEYS)
    kwargs: dict[str, Any] = {}
    for f in fields(ClosedLoopSettings):
        if not f.repr or not reader.has(f.name):
            continue
        if f.name == "seed":
            kwargs["seed"] = reader.integer("seed", minimum=0)
        elif isinstance(f.default, tuple):
            values = reader.number_list(f.name)
            if len(values) != 2:
                raise reader.error(f.name, reader.raw(f.name), "a list of two numbers [low, high]")
            kwargs[f.name] = tuple(values)
        else:
            kwargs[f.name] = reader.number(f.name)
    try:
        settings = ClosedLoopSettings(**kwargs)
    except ConfigError as exc:
        raise ConfigError(f"{reader.where()}: {exc}") from None
    plant = load_model(reader.path("plant")) if reader.has("plant") else None
    d = closed_loop_dataset(settings, plant)
    name = reader.string("write", default_name)
    meta = {**d.meta, "name": name}
    return Dataset(d.t_s, d.voltage_v, d.temperature_c, d.columns, meta, input_column=d.input_column), name


def _experiment(reader: ConfigReader, default_name: str) -> tuple[Dataset, str]:
    """Run an experiment file on the simulated board (see :mod:`.board_data`)."""
    from .board_data import experiment_dataset  # the board stack is only needed for such entries

    reader.check_keys(EXPERIMENT_KEYS, required=("config",))
    config = reader.path("config")
    if not config.exists():
        raise reader.error("config", reader.raw("config"), f"an existing experiment file ({config})")
    plant = reader.path("plant") if reader.has("plant") else None
    if plant is not None and not plant.exists():
        raise reader.error("plant", reader.raw("plant"), f"an existing plant file ({plant})")
    d = experiment_dataset(
        config,
        plant,
        noise_std_c=reader.number("noise_std_c", minimum=0.0) if reader.has("noise_std_c") else None,
        seed=reader.integer("seed", minimum=0) if reader.has("seed") else None,
        name=reader.string("write") if reader.has("write") else None,  # default: the experiment's name
    )
    return d, str(d.meta.get("name", default_name))


def _models(reader: ConfigReader) -> tuple[ModelSpec | NetworkModelSpec, ...]:
    items = reader.raw("structures")
    if not isinstance(items, list) or not items:
        raise reader.error("structures", items, f"a non-empty list of {ENTRY_KINDS} mappings")
    specs: list[ModelSpec | NetworkModelSpec] = []
    seen: set[str] = set()
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise reader.error(f"structures[{i}]", item, f"a {ENTRY_KINDS} mapping")
        sub = ConfigReader(item, reader.source, f"structures[{i}]")
        if is_network_entry(item):
            net = network_entry(sub, f"model{i + 1}")
            if net.name in seen:
                raise sub.error("name", net.name, "a name not used by another structure of this job")
            seen.add(net.name)
            specs.append(net)
            continue
        sub.check_keys(MODEL_SPEC_KEYS, required=("n",))
        structure = structure_from_reader(
            ConfigReader({k: v for k, v in item.items() if k in STRUCTURE_KEYS}, reader.source, sub.prefix)
        )
        name = plain_name(sub.string("name", f"model{i + 1}"), sub.where("name"))
        if name in seen:
            raise sub.error("name", name, "a name not used by another structure of this job")
        seen.add(name)
        allowed = (*structure.param_names, "ambient_c")
        fixed = _named_numbers(sub, "fixed", allowed)
        start = _named_numbers(sub, "start", allowed)
        if start and not all(k in start for k in structure.param_names):
            missing = [k for k in structure.param_names if k not in start]
            raise ConfigError(
                f"{sub.where('start')}: give all parameters or none; missing {', '.join(missing)}"
            )
        bounds = {}
        bsec = sub.section("bounds", {})
        for k in bsec.data:
            if k not in allowed:
                raise ConfigError(
                    f"{bsec.where(str(k))}: not a parameter of ({structure.label()}); "
                    f"allowed: {', '.join(allowed)}"
                )
            pair = bsec.raw(k)
            if not isinstance(pair, list) or len(pair) != 2:
                raise bsec.error(k, pair, "[lower, upper] (use .inf for no bound)")
            lo, hi = (bound_value(x, bsec.where(k)) for x in pair)
            if not lo < hi:
                raise bsec.error(k, pair, "lower < upper")
            bounds[k] = (lo, hi)
        specs.append(ModelSpec(name, structure, fixed, bounds, start))
    return tuple(specs)


def _named_numbers(reader: ConfigReader, key: str, allowed: Sequence[str]) -> dict[str, float]:
    sec = reader.section(key, {})
    for k in sec.data:
        if k not in allowed:
            raise ConfigError(
                f"{sec.where(str(k))}: not a parameter of this structure{_hint(k, allowed)}; "
                f"allowed: {', '.join(allowed)}"
            )
    return {k: sec.number(k) for k in sec.data}


def _hint(word: str, allowed: Sequence[str]) -> str:
    from ..config import did_you_mean

    return did_you_mean(word, allowed)
