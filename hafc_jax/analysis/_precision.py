"""The analysis' entry points refuse JAX's float32 default, as ``simulate`` does
(``closed_loop._simulate.check_precision``): in float32 the characteristic polynomials'
coefficients and the margins' crossover searches lose digits silently (a margin off in its
second digit), and nothing in the result says so."""


class PrecisionError(ValueError):
    """JAX is in float32 and float32 was not asked for (one line)."""


def check_precision(what: str) -> None:
    """Raise :class:`PrecisionError` unless JAX's x64 is on or ``HAFC_JAX_X64=0`` asks for
    float32 (for throughput studies only)."""
    import hafc_jax

    if hafc_jax.float32_by_accident():
        raise PrecisionError(
            f"{what}: JAX is in float32: call hafc_jax.enable_x64() before the analysis (or set "
            "HAFC_JAX_X64=0 to ask for float32, for throughput studies only)"
        )
