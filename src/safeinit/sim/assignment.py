"""Who avoids whom: the small integer program of the safety-aware controller (docs/method.md section 3).

The program
-----------
Vehicles ``0..N-1``; ``V[i, j]`` is the pairwise value of the ordered pair (i, j) (``+inf`` when
j is far away or not flying); ``s_1 < ... < s_L`` are the safety levels (``safety.threshold``).

* Pair {i, j} is in *conflict* when ``m_ij = min(V_ij, V_ji) <= s_L``; its *danger*
  ``d_ij = #{l : m_ij <= s_l}`` (1..L) says how many levels it has crossed.
* Binary ``u_ij`` for every ordered conflict pair ("i avoids j"; ``u_ij = 0`` is forced for a
  non-conflict pair), subject to

      sum_j u_ij <= 1        for every i          (a vehicle avoids at most one other)
      u_ij + u_ji <= 1       for every pair {i,j} (one avoider per pair)

* Lexicographic objective, highest priority first:

  (a)  cover   = sum_ij u_ij                      conflict pairs covered (each at most once);
  (a') positive = sum_ij [V_ij > 0] u_ij          only with ``prefer_positive_avoider``: avoiders
                                                  that are still safe against their partner;
  (b)  keep    = sum_i u_{i, prev_i}              vehicles that keep last step's partner
                                                  (``prev_i = -1``: nothing to keep);
  (c)  lowdir  = sum_ij c_ij u_ij,  c_ij = 2 d_ij if V_ij <= V_ji else d_ij
                                                  prefer the lower-value direction, weighted by
                                                  danger (equal values: both directions count 2);
  (d)  the lexicographically smallest partner vector ``(p_0, ..., p_{N-1})`` where "none" counts
       as larger than every vehicle index.

  ``objective_order="keep_first"`` (default) ranks (b) before (c); ``"value_first"`` ranks (c)
  before (b), which is the order that makes the avoider swap every step (docs/method.md section 3).

Because every term is a sum over vehicles of a per-vehicle gain that depends only on that
vehicle's own choice, the lexicographic objective is scalarised exactly into one integer
``sum_i gain[i, p_i]`` with weights such that no total of a lower level can reach one unit of a
higher level.  The only coupling constraint is ``u_ij + u_ji <= 1``, so the program splits into
the connected components of the conflict graph, each solved by a depth-first branch-and-bound:
vehicles in index order, each trying its conflict partners in increasing index and then "none";
an incumbent is replaced only by a strictly better score, so the first optimum found is the
lexicographically smallest partner vector (d), and a branch whose score plus the sum of the
remaining vehicles' best gains cannot beat the incumbent is pruned.  The lexicographically
smallest vector of the whole problem is the concatenation of the components' smallest vectors.

``assign_avoiders_nb`` is the numba function that the simulator kernel calls every step;
``assign_avoiders`` is its Python wrapper; ``assign_avoiders_milp`` solves the same program with
``scipy.optimize.milp`` level by level and serves only as an independent check in the tests.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

NONE = -1  # partner index meaning "avoids nobody"
OBJECTIVE_ORDERS = ("keep_first", "value_first")

AssignmentWork = namedtuple("AssignmentWork", [
    "partner", "danger", "option_partner", "option_gain", "n_options", "component", "members",
    "stack", "suffix_bound", "choice", "partial", "best_choice"])
AssignmentWork.__doc__ = """The work arrays of :func:`assign_avoiders_into` for a team of ``N``
(int64; :func:`assignment_work`): ``partner[N]`` (the result), ``danger``, ``option_partner``,
``option_gain`` ``[N, N]``, ``n_options``, ``component``, ``members``, ``stack`` ``[N]``, and
the branch-and-bound's ``suffix_bound``, ``partial`` ``[N + 1]``, ``choice``, ``best_choice``
``[N]``. The simulator keeps one per run, so a step allocates nothing; every call resets what
it reads."""


@njit(cache=True)
def assignment_work(n) -> AssignmentWork:
    """Fresh :class:`AssignmentWork` arrays for a team of ``n`` vehicles."""
    i64 = np.int64
    return AssignmentWork(np.full(n, NONE, dtype=i64), np.zeros((n, n), dtype=i64),
                          np.empty((n, n), dtype=i64), np.zeros((n, n), dtype=i64),
                          np.zeros(n, dtype=i64), np.full(n, -1, dtype=i64),
                          np.empty(n, dtype=i64), np.empty(n, dtype=i64),
                          np.zeros(n + 1, dtype=i64), np.full(n, -1, dtype=i64),
                          np.zeros(n + 1, dtype=i64), np.full(n, -1, dtype=i64))


# --------------------------------------------------------------------------------------------
# Conflict graph and per-vehicle gains (shared by the exact search and the objective evaluator)
# --------------------------------------------------------------------------------------------
@njit(cache=True)
def danger_level(v_ij, v_ji, levels):
    """Number of safety levels that the pair's smaller value is at or below (0: no conflict)."""
    m = min(v_ij, v_ji)
    count = 0
    for level in levels:
        if m <= level:
            count += 1
    return count


@njit(cache=True)
def conflict_matrix(values, levels):
    """``danger[N, N]`` (int64, symmetric, zero diagonal): danger level of every pair, 0 = none."""
    n = values.shape[0]
    danger = np.zeros((n, n), dtype=np.int64)
    _fill_conflict_matrix(values, levels, danger)
    return danger


@njit(cache=True)
def _fill_conflict_matrix(values, levels, danger):
    """:func:`conflict_matrix` into ``danger[N, N]``, diagonal zeroed."""
    n = values.shape[0]
    for i in range(n):
        danger[i, i] = 0
        for j in range(i + 1, n):
            d = danger_level(values[i, j], values[j, i], levels)
            danger[i, j] = d
            danger[j, i] = d


@njit(cache=True)
def _any_conflict(values, levels):
    """True when some pair has ``min(V_ij, V_ji) <= max(levels)``."""
    level = levels.max()
    n = values.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            if min(values[i, j], values[j, i]) <= level:
                return True
    return False


@njit(cache=True)
def _term_weights(n, n_levels, keep_first, prefer_positive):
    """Integer weights ``(w_cover, w_positive, w_keep, w_lowdir)`` that scalarise the program.

    Each weight exceeds the largest possible total of all lower-priority terms, so comparing
    scalar scores is the same as comparing the lexicographic tuples.
    """
    max_lowdir = 2 * n_levels * n  # c_ij <= 2 L per avoider, at most n avoiders
    max_keep = n
    if keep_first:
        w_lowdir = 1
        w_keep = max_lowdir + 1
        below_positive = max_keep * w_keep + max_lowdir
    else:
        w_keep = 1
        w_lowdir = max_keep + 1
        below_positive = max_lowdir * w_lowdir + max_keep
    if prefer_positive:
        w_positive = below_positive + 1
        below_cover = n * w_positive + below_positive
    else:
        w_positive = 0
        below_cover = below_positive
    w_cover = below_cover + 1
    return w_cover, w_positive, w_keep, w_lowdir


@njit(cache=True)
def _pair_terms(values, danger, previous, i, j):
    """The four objective terms ``(cover, positive, keep, lowdir)`` of the choice "i avoids j"."""
    d = danger[i, j]
    lowdir = 2 * d if values[i, j] <= values[j, i] else d
    positive = 1 if values[i, j] > 0.0 else 0
    keep = 1 if previous[i] == j else 0
    return 1, positive, keep, lowdir


# --------------------------------------------------------------------------------------------
# Exact branch-and-bound search
# --------------------------------------------------------------------------------------------
@njit(cache=True)
def _solve_component(members, n_members, option_partner, option_gain, n_options, partner, work):
    """Depth-first branch-and-bound over one connected component of the conflict graph.

    ``members[:n_members]`` are the component's vehicles in increasing index;
    ``option_partner[v, :n_options[v]]`` their conflict partners in increasing index with the
    scalar gains ``option_gain``; "none" (gain 0) is tried last.  Writes the optimum into
    ``partner`` (lexicographically smallest among the optima, see the module docstring); the
    search's arrays are those of ``work`` (an :class:`AssignmentWork`), reset here.
    """
    UNDECIDED = -2
    # suffix_bound[k]: the most that positions k.. can still add (each vehicle's best option)
    suffix_bound = work.suffix_bound
    suffix_bound[n_members] = 0
    for k in range(n_members - 1, -1, -1):
        v = members[k]
        best_v = 0
        for c in range(n_options[v]):
            best_v = max(best_v, option_gain[v, c])
        suffix_bound[k] = suffix_bound[k + 1] + best_v

    choice = work.choice  # option index tried at each depth
    partial = work.partial  # score of depths < k
    best_choice = work.best_choice
    for k in range(n_members):
        choice[k] = -1
        best_choice[k] = -1
    for k in range(n_members + 1):
        partial[k] = 0
    best_score = np.int64(-1)
    for k in range(n_members):
        partner[members[k]] = UNDECIDED

    k = 0
    while k >= 0:
        if k == n_members:  # a complete assignment
            if partial[k] > best_score:
                best_score = partial[k]
                best_choice[:n_members] = choice[:n_members]
            k -= 1
            continue
        v = members[k]
        # next admissible option at depth k: a partner that does not already avoid v, or none
        c = choice[k] + 1
        while c < n_options[v] and partner[option_partner[v, c]] == v:
            c += 1
        if c > n_options[v]:  # options exhausted: backtrack
            choice[k] = -1
            partner[v] = UNDECIDED
            k -= 1
            continue
        choice[k] = c
        gain = option_gain[v, c] if c < n_options[v] else 0
        partner[v] = option_partner[v, c] if c < n_options[v] else NONE
        partial[k + 1] = partial[k] + gain
        if partial[k + 1] + suffix_bound[k + 1] <= best_score:
            continue  # cannot beat the incumbent (ties lose to it): next sibling
        k += 1

    for k in range(n_members):
        v = members[k]
        c = best_choice[k]
        partner[v] = option_partner[v, c] if c < n_options[v] else NONE


@njit(cache=True)
def assign_avoiders_nb(values, levels, previous, keep_first, prefer_positive):
    """Exact solution of the assignment program (module docstring); numba-callable.

    Parameters
    ----------
    values : float64[N, N]
        ``V[i, j]`` of every ordered pair (diagonal ignored; ``+inf`` = no conflict possible).
    levels : float64[L]
        Safety levels (``safety.threshold``); a pair conflicts when ``min(V_ij, V_ji) <= max``.
    previous : int64[N]
        Last step's partner of every vehicle, ``-1`` for none.
    keep_first : bool
        True: keep-partner (b) ranks before lower-value direction (c); False: the reverse.
    prefer_positive : bool
        Rank "avoider has ``V_ij > 0``" right after coverage.

    Returns
    -------
    int64[N]
        Partner of every vehicle (the vehicle it avoids), ``-1`` for none.
    """
    work = assignment_work(values.shape[0])
    assign_avoiders_into(values, levels, previous, keep_first, prefer_positive, work)
    return work.partner


@njit(cache=True, inline="always")
def assign_avoiders_into(values, levels, previous, keep_first, prefer_positive, work):
    """:func:`assign_avoiders_nb` into ``work.partner``, with the work arrays of ``work`` (an
    :class:`AssignmentWork` of the team's size): the same partners, and nothing allocated."""
    n = values.shape[0]
    partner = work.partner
    partner[:] = NONE
    if not _any_conflict(values, levels):
        return  # the common case in a simulation step: nothing to solve
    danger = work.danger
    _fill_conflict_matrix(values, levels, danger)
    w_cover, w_positive, w_keep, w_lowdir = _term_weights(
        n, levels.shape[0], keep_first, prefer_positive
    )

    # options of every vehicle: its conflict partners in increasing index, with scalar gains
    option_partner, option_gain, n_options = work.option_partner, work.option_gain, work.n_options
    n_options[:] = 0
    for i in range(n):
        for j in range(n):
            if j != i and danger[i, j] > 0:
                cover, positive, keep, lowdir = _pair_terms(values, danger, previous, i, j)
                c = n_options[i]
                option_partner[i, c] = j
                option_gain[i, c] = (
                    cover * w_cover + positive * w_positive + keep * w_keep + lowdir * w_lowdir
                )
                n_options[i] = c + 1

    # connected components of the conflict graph (labels by flood fill from the lowest index)
    component, members, stack = work.component, work.members, work.stack
    component[:] = -1
    for root in range(n):
        if component[root] >= 0 or n_options[root] == 0:
            continue
        component[root] = root
        stack[0] = root
        top = 1
        while top > 0:
            top -= 1
            v = stack[top]
            for c in range(n_options[v]):
                u = option_partner[v, c]
                if component[u] < 0:
                    component[u] = root
                    stack[top] = u
                    top += 1
        n_members = 0  # the component's vehicles, in increasing index
        for v in range(n):
            if component[v] == root:
                members[n_members] = v
                n_members += 1
        _solve_component(members, n_members, option_partner, option_gain, n_options, partner,
                         work)


@njit(cache=True)
def objective_terms_nb(values, levels, previous, partner):
    """``(cover, positive, keep, lowdir)`` of a partner vector, in the program's terms."""
    danger = conflict_matrix(values, levels)
    cover = 0
    positive = 0
    keep = 0
    lowdir = 0
    for i in range(values.shape[0]):
        j = partner[i]
        if j >= 0:
            t_cover, t_positive, t_keep, t_lowdir = _pair_terms(values, danger, previous, i, j)
            cover += t_cover
            positive += t_positive
            keep += t_keep
            lowdir += t_lowdir
    return cover, positive, keep, lowdir


# --------------------------------------------------------------------------------------------
# Python interface
# --------------------------------------------------------------------------------------------
def _prepare(values, thresholds, previous, objective_order):
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.ndim != 2 or values.shape[0] != values.shape[1]:
        raise ValueError(f"values must be a square [N, N] matrix, got shape {values.shape}")
    if np.isnan(values).any():
        raise ValueError("values must not contain NaN (+inf means no conflict)")
    levels = np.sort(np.atleast_1d(np.asarray(thresholds, dtype=np.float64)))
    if levels.ndim != 1 or levels.size == 0 or not np.isfinite(levels).all():
        raise ValueError(f"thresholds must be one or more finite numbers, got {thresholds!r}")
    n = values.shape[0]
    if previous is None:
        previous = np.full(n, NONE, dtype=np.int64)
    previous = np.ascontiguousarray(previous, dtype=np.int64)
    if previous.shape != (n,) or (previous < NONE).any() or (previous >= n).any():
        raise ValueError(f"previous must be {n} partner indices in [-1, {n - 1}]")
    if objective_order not in OBJECTIVE_ORDERS:
        raise ValueError(f"objective_order must be one of {OBJECTIVE_ORDERS}, got {objective_order!r}")
    return values, levels, previous


def assign_avoiders(
    values,
    thresholds=(1.5,),
    previous=None,
    objective_order: str = "keep_first",
    prefer_positive_avoider: bool = False,
) -> np.ndarray:
    """Exact assignment (module docstring): partner index of every vehicle, ``-1`` for none.

    ``values[N, N]`` pairwise values (``+inf`` for pairs that cannot conflict), ``thresholds``
    one level or several (metres of value), ``previous[N]`` last step's partners.
    """
    values, levels, previous = _prepare(values, thresholds, previous, objective_order)
    return assign_avoiders_nb(
        values, levels, previous, objective_order == "keep_first", bool(prefer_positive_avoider)
    )


def objective_tuple(
    values,
    partner,
    thresholds=(1.5,),
    previous=None,
    objective_order: str = "keep_first",
    prefer_positive_avoider: bool = False,
) -> tuple[int, ...]:
    """The lexicographic objective of ``partner`` as a tuple in priority order (larger = better).

    ``(cover, [positive,] keep, lowdir)`` for keep_first, ``(cover, [positive,] lowdir, keep)``
    for value_first; the tie-break (d) is not part of it.
    """
    values, levels, previous = _prepare(values, thresholds, previous, objective_order)
    cover, positive, keep, lowdir = objective_terms_nb(
        values, levels, previous, np.asarray(partner, dtype=np.int64)
    )
    middle = (keep, lowdir) if objective_order == "keep_first" else (lowdir, keep)
    head = (cover, positive) if prefer_positive_avoider else (cover,)
    return tuple(int(t) for t in head + middle)


def is_feasible(values, partner, thresholds=(1.5,)) -> bool:
    """True when ``partner`` assigns only conflict pairs and never both directions of one."""
    values = np.asarray(values, dtype=np.float64)
    levels = np.atleast_1d(np.asarray(thresholds, dtype=np.float64))
    danger = conflict_matrix(np.ascontiguousarray(values), np.ascontiguousarray(levels))
    for i, j in enumerate(np.asarray(partner)):
        if j == NONE:
            continue
        if j < 0 or j >= len(partner) or j == i or danger[i, j] == 0 or partner[j] == i:
            return False
    return True


def assign_avoiders_milp(
    values,
    thresholds=(1.5,),
    previous=None,
    objective_order: str = "keep_first",
    prefer_positive_avoider: bool = False,
    method: str = "sequential",
) -> np.ndarray:
    """The same program solved with ``scipy.optimize.milp`` (HiGHS, zero MIP gap); tests only.

    ``method="sequential"``: each objective level is maximised with the optimum of every higher
    level fixed (integer objectives, so ``>= optimum - 0.5`` is exact), then the partner of
    vehicle 0, 1, ... is minimised in turn ("none" counts as ``N``), which reproduces (d).
    ``method="weighted"``: one solve of the levels combined with weights ``(total of all lower
    levels + 1)`` computed here from the coefficients (independently of the exact solver's
    scalarisation); it attains the lexicographic optimum but not necessarily tie-break (d).
    """
    from scipy.optimize import LinearConstraint, milp

    values, levels, previous = _prepare(values, thresholds, previous, objective_order)
    n = values.shape[0]
    danger = conflict_matrix(values, levels)
    arcs = [(i, j) for i in range(n) for j in range(n) if i != j and danger[i, j] > 0]
    partner = np.full(n, NONE, dtype=np.int64)
    if not arcs:
        return partner
    n_var = len(arcs)

    rows, lower, upper = [], [], []
    for i in range(n):  # sum_j u_ij <= 1
        row = np.array([1.0 if a[0] == i else 0.0 for a in arcs])
        if row.any():
            rows.append(row), lower.append(-np.inf), upper.append(1.0)
    for k, (i, j) in enumerate(arcs):  # u_ij + u_ji <= 1
        if i < j:
            row = np.zeros(n_var)
            row[k] = 1.0
            row[arcs.index((j, i))] = 1.0
            rows.append(row), lower.append(-np.inf), upper.append(1.0)

    terms = np.array([objective_terms_for_arc(values, danger, previous, i, j) for i, j in arcs])
    cover, positive, keep, lowdir = terms.T
    order = [cover] + ([positive] if prefer_positive_avoider else [])
    order += [keep, lowdir] if objective_order == "keep_first" else [lowdir, keep]

    def solve(cost):
        res = milp(
            c=cost,
            constraints=LinearConstraint(np.array(rows), np.array(lower), np.array(upper)),
            integrality=np.ones(n_var),
            bounds=(0, 1),
            options={"mip_rel_gap": 0.0},
        )
        if not res.success:
            raise RuntimeError(f"milp failed: {res.message}")
        return res

    if method == "weighted":
        combined = np.zeros(n_var)
        lower_total = 0.0  # the most that all lower levels together can contribute
        for coef in reversed(order):  # lowest priority first
            weight = lower_total + 1.0
            combined += weight * coef
            # at most n avoiders, each adding at most the largest coefficient of this level
            lower_total += weight * n * float(coef.max())
        res = solve(-combined)
    elif method == "sequential":
        for coef in order:
            res = solve(-coef.astype(float))
            rows.append(coef.astype(float)), lower.append(-res.fun - 0.5), upper.append(np.inf)
        for i in range(n):  # minimise vehicle i's partner index, none = n
            own = np.array([1.0 if a[0] == i else 0.0 for a in arcs])
            if not own.any():
                continue
            index_minus_n = np.array([a[1] - n if a[0] == i else 0.0 for a in arcs])
            res = solve(index_minus_n)
            # fix it: sum_j (j - n) u_ij == optimum
            rows.append(index_minus_n), lower.append(res.fun - 0.5), upper.append(res.fun + 0.5)
    else:
        raise ValueError(f"method must be 'sequential' or 'weighted', got {method!r}")
    u = np.rint(res.x).astype(bool)
    for k, (i, j) in enumerate(arcs):
        if u[k]:
            partner[i] = j
    return partner


def objective_terms_for_arc(values, danger, previous, i, j):
    """The four objective terms of "i avoids j" (Python access to the shared definition)."""
    return _pair_terms(values, danger, previous, i, j)
