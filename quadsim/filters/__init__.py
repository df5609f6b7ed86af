"""The filters as the experiment sees them: registry entries (``entries``: how to build a filter and a population
of it, what can be tuned, how it looks, which sensor it needs), what each needs from a scenario (``scenario``: its
process model and default parameters), the package's own filters (``builtin``) and the ``oracle``, which flies on
the true state. ``quadsim.registry.FILTERS`` loads ``builtin`` and ``oracle`` the first time it is asked."""

from quadsim.filters.entries import (REQUIRED_ATTRIBUTES, REQUIRED_METHODS, FilterEntry, Tunable, check_built,
                                     estimator_names, filter_option, layout_problem, refusal, refuse, resolve,
                                     unmodelled_pitch)
from quadsim.filters.scenario import (default_filter_params, default_params_for, filter_model, model_of,
                                      model_params, unmodelled_wind)
from quadsim.world.sensors import sensors_of

__all__ = ["REQUIRED_ATTRIBUTES", "REQUIRED_METHODS", "FilterEntry", "Tunable", "check_built", "default_filter_params",
           "default_params_for", "estimator_names", "filter_model", "filter_option", "layout_problem", "model_of",
           "model_params", "refusal", "refuse", "resolve", "sensors_of", "unmodelled_pitch", "unmodelled_wind"]
