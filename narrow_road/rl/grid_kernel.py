"""An optional compiled step for GridRoad-v0's native vector env (numba, the ``fast`` extra).

:class:`narrow_road.rl.grid_vector.GridRoadVectorEnv` plays a stochastic table human (the Laplace model) in
its lean step as some 35 numpy calls over the games, each of which costs 5-10 us in place at 1,024 envs
whatever it does.  :func:`table_step` (or the default ensemble) is the same step as one loop over the games, compiled by numba when it
is installed: the human's draw from each game's next uniform, the step-table key and its gathers, the
parked agent's wait (move by move, from the same uniforms, adding the same numbers in the same order), the
restart of the games that ended at the last step, and the observation and mask rows.  The same arithmetic on
the same tables, so the same episodes bit for bit (``tests/test_rl_grid_kernel.py``).  Without numba
:func:`table_step` is None and the env keeps its numpy step.
"""
from __future__ import annotations

import os
from functools import lru_cache

PARKED = 4


def _table_step(r_in, t_in, sc_in, acts, restart, at, flat, base, K, cumT, ens, cum_all, U, qoff, pos, to, scores,
                rc, reward, code, illegal, loff, last_t, w_to, w_da, w_dh, w_dr, w_code, obs_tab, mask_tab, R,
                r_out, t_out, sc_out, rew, term, trunc, ill_out, obs, mask, oc_out, ended):
    """One step of every game (see the module doc; the arrays are the lean step's tables, ``w_*`` its waits'
    moves per (last step of the cap, compact state, human's move)).  The human's cumulative values are the
    state's column of ``cumT`` (a table human) or, ``ens``, the game's row ``t * U + qoff + pos[state]`` of
    ``cum_all`` (an ensemble: each game's class and step).  Returns ``ended games * (K + 1) + the
    fewest uniforms any game has left``; ``-1 - i`` (and nothing changed) when game ``i`` (not restarting) has an
    action outside 0..3."""
    n = r_in.shape[0]
    for i in range(n):                 # the actions checked first, so a bad one changes nothing
        if not restart[i] and (acts[i] < 0 or acts[i] > 3):
            return -1 - i
    ne = 0
    budget = K
    for i in range(n):
        r = r_in[i]
        p = at[i]
        u = flat[p]
        if not restart[i]:             # a restarting game draws nothing (its move is ignored)
            p += 1
        t = t_in[i]
        if ens:
            x = t * U + qoff[i] + pos[r]
            h = (cum_all[x, 0] < u) + (cum_all[x, 1] < u) + (cum_all[x, 2] < u)
        else:
            h = (cumT[0, r] < u) + (cumT[1, r] < u) + (cumT[2, r] < u)
        k = r * 16 + (0 if restart[i] else acts[i]) * 4 + h      # a restarting game's action is ignored
        if t >= last_t:
            k += loff
        jn = to[k]
        s0 = sc_in[i, 0] + scores[k, 0]
        s1 = sc_in[i, 1] + scores[k, 1]
        rw = scores[k, rc] if rc >= 0 else reward[k]
        o = code[k]
        ill_out[i] = illegal[k]
        tn = t + 1
        if restart[i]:
            s0 = 0.0
            s1 = 0.0
            tn = 0
        if o == PARKED:                # the agent parked: the human drives on within the step
            while True:
                last = 1 if tn >= last_t else 0
                u = flat[p]
                p += 1
                if ens:
                    y = tn * U + qoff[i] + pos[jn]
                    hh = (cum_all[y, 0] < u) + (cum_all[y, 1] < u) + (cum_all[y, 2] < u)
                else:
                    hh = (cumT[0, jn] < u) + (cumT[1, jn] < u) + (cumT[2, jn] < u)
                x = (last * R + jn) * 4 + hh
                jn = w_to[x]
                s0 += w_da[x]
                s1 += w_dh[x]
                rw += w_dr[x]
                o = w_code[x]
                tn += 1
                if last == 1 or o != PARKED:
                    break
        at[i] = p
        left = base[i] + K - p
        if left < budget:
            budget = left
        rew[i] = rw
        sc_out[i, 0] = s0
        sc_out[i, 1] = s1
        t_out[i] = tn
        oc_out[i] = o
        term[i] = o == 1 or o == 2
        trunc[i] = o == 3
        for c in range(4):
            obs[i, c] = obs_tab[jn, c]
        if o != 0:                     # ended: it waits in the sentinel state until the next step
            ended[ne] = i
            ne += 1
            jn = R - 1
        for c in range(4):
            mask[i, c] = mask_tab[jn, c]
        r_out[i] = jn
    return ne * (K + 1) + budget


@lru_cache(maxsize=1)
def table_step():
    """The compiled :func:`_table_step`, or None without numba (or with ``NARROW_ROAD_NO_NUMBA=1``)."""
    if os.environ.get("NARROW_ROAD_NO_NUMBA"):
        return None
    try:
        import numba  # lazy: ~1 s to import, only for the envs that use it
    except ImportError:
        return None
    return numba.njit(cache=True, nogil=True)(_table_step)
