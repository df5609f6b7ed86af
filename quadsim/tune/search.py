"""The search: pymoo's GA, asked and told one population at a time, from a first population that holds the
starting points, and what it found (``TuningResult``)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from estimators import FilterParams
from quadsim.cli import Terminated
from quadsim.filters import resolve
from quadsim.seeding import stream
from quadsim.tune.costs import population_costs
from quadsim.tune.data import TuningData
from quadsim.tune.space import SearchSpace, TuningConfig


@dataclass(frozen=True)
class TuningResult:
    best: FilterParams
    best_cost: float
    trace: list[dict]  # per generation: generation, evaluations, best, mean
    seeds_cost: dict[str, float]  # named starting candidates and their cost on the tuning data
    stopped: str
    interrupted: BaseException | None = None  # the Ctrl-C or SIGTERM that ended the search early (best so far)


def tune(filter_name: str, cost: str, data: TuningData, tuning: TuningConfig, *, seed: int,
         starts: dict[str, FilterParams], progress=None) -> TuningResult:
    """Run pymoo's GA (ask and tell) from a first population that holds ``starts``.

    A Ctrl-C or SIGTERM during the search ends it: the best of the finished generations is returned with the
    signal in ``interrupted`` (re-raised if no generation has finished)."""
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.population import Population
    from pymoo.core.problem import Problem
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM

    base = next(iter(starts.values()))
    space = SearchSpace(resolve(filter_name), tuning, base)
    rng = stream(seed, "optimiser")
    first = rng.uniform(space.lower, space.upper, size=(tuning.population, space.n_var))
    for i, params in enumerate(list(starts.values())[: tuning.population]):
        first[i] = space.encode(params)

    problem = Problem(n_var=space.n_var, n_obj=1, xl=space.lower, xu=space.upper)
    algorithm = GA(pop_size=tuning.population, sampling=Population.new(X=first),
                   crossover=SBX(prob=tuning.crossover_probability), eliminate_duplicates=True,
                   mutation=PM(prob=1.0, prob_var=tuning.mutation_rate))
    algorithm.setup(problem, termination=("n_gen", tuning.generations), seed=int(rng.integers(2**31)))

    def evaluate(X: np.ndarray) -> np.ndarray:
        return population_costs(filter_name, [space.decode(x) for x in X], data, cost)

    start_costs = evaluate(np.array([space.encode(p) for p in starts.values()]))
    trace, history, evaluations = [], [], 0
    stopped = f"{tuning.generations} generations"
    interrupted, best_x, best = None, None, float("inf")
    t0 = time.perf_counter()
    try:
        while algorithm.has_next():
            pop = algorithm.ask()
            F = evaluate(pop.get("X"))
            pop.set("F", F[:, None])
            algorithm.tell(infills=pop)
            evaluations += len(pop)
            # copied after each generation: a signal inside the next ask/tell may leave pymoo's state half-updated
            best_x, best = algorithm.opt.get("X")[0].copy(), float(algorithm.opt.get("F")[0, 0])
            finite = F[np.isfinite(F)]
            trace.append({"generation": len(trace) + 1, "evaluations": evaluations, "best": best,
                          "mean": float(finite.mean()) if finite.size else float("inf")})
            history.append(best)
            if progress is not None:
                progress(trace[-1], evaluations / (time.perf_counter() - t0))
            window = tuning.stall_generations
            if len(history) > window:
                old = history[-window - 1]
                if abs(old - best) <= tuning.tolerance * max(abs(old), 1e-300):
                    stopped = f"best cost changed by less than {tuning.tolerance:g} over {window} generations"
                    break
    except (KeyboardInterrupt, Terminated) as signal_:
        if best_x is None:
            raise
        interrupted = signal_
        stopped = f"interrupted after generation {len(trace)}"
    return TuningResult(best=space.decode(best_x), best_cost=best, trace=trace,
                        seeds_cost=dict(zip(starts, map(float, start_costs))), stopped=stopped,
                        interrupted=interrupted)


