"""The real closed loop as the sweep's backend: base config + overrides -> (config, params, sim)."""

from __future__ import annotations

from pathlib import Path

from .spec import SpecError, SweepSpec, resolve_base


def _one_line(exc: Exception) -> str:
    errors = getattr(exc, "errors", None)
    if callable(errors):  # pydantic ValidationError: first problem, on one line
        try:
            err = exc.errors()[0]
            loc = ".".join(str(p) for p in err.get("loc", ()))
            return f"{loc}: {err.get('msg', '')}" if loc else str(err.get("msg", exc))
        except Exception:  # pragma: no cover - fall back to the text
            pass
    return " ".join(str(exc).split())


def closed_loop_backend(spec: SweepSpec, spec_path: str | Path | None = None):
    """(config, base_params, simulate_batch) for a spec, from hafc_jax.closed_loop.

    ``simulate_batch`` is the closed loop's: plain Python around a jitted, cached function.
    """
    try:
        from hafc_jax.closed_loop import default_params, load_config, simulate_batch
    except ImportError as exc:
        raise SpecError(f"the closed loop (hafc_jax.closed_loop) is not available: {exc}") from None
    base = resolve_base(spec.base, spec_path)
    try:
        config = load_config(base, overrides=dict(spec.overrides), parse_strings=False)
    except (ValueError, TypeError, KeyError) as exc:
        raise SpecError(f"config {base}: {_one_line(exc)}") from None
    params = default_params(config)
    sim = simulate_batch
    if spec.output.gradients:  # [output] gradients: J and dJ/dln(p) as extra metrics
        from .gradients import check_gradient_values, with_gradients
        from .grid import expand

        check_gradient_values(spec, expand(spec), params)
        sim = with_gradients(spec, simulate_batch)
    return config, params, sim, base


def metric_names(spec: SweepSpec) -> tuple[str, ...] | None:
    """The closed loop's metrics (``Engine.metric_names``: a resumed file of others is refused
    before anything runs); None where ``[output] gradients`` adds its own (checked at the first
    chunk instead)."""
    if spec.output.gradients:
        return None
    from hafc_jax.closed_loop import Metrics

    return tuple(Metrics._fields)


def prepare(config):
    """A callable that trims and linearises the config's condition once, eagerly (the closed
    loop caches it), so that the runner's shape probe does not trace the trim, and refuses a
    condition that does not trim. run_sweep calls it only when something is to be simulated:
    redrawing a finished sweep costs no trim."""

    def build_now():
        from hafc_jax.closed_loop import BuildError, check_trim

        try:
            check_trim(config)
        except BuildError as exc:  # e.g. "GTM trim did not converge at ..."
            raise SpecError(f"cannot build the plant for this config: {_one_line(exc)}") from None

    return build_now
