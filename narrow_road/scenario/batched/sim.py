"""``BatchedScene``: N episodes of the continuous road as numpy arrays, step for step as ``NarrowRoadEnv``.

Everything :class:`~narrow_road.scenario.env.NarrowRoadEnv` does in one ``step`` is done here for N envs at
once, in the same order and with the same floating-point formulas:

* the ego's manoeuvre (or continuous action) and the oncoming driver's decision, each through
  :meth:`Controller.apply <narrow_road.scenario.controller.Controller.apply>`'s mode machine;
* ``frames`` simulation frames: :meth:`Controller.command` (modes, speed target, the safety envelope's
  path gap and clear-road tests, the stop-before-the-bay-end constraint) and highway-env's lateral
  controller (``ControlledVehicle.steering_control``), then highway-env's kinematic bicycle model
  (``Vehicle.step``, with its speed clip) and its collision test (``RoadObject.handle_collisions``: the
  spherical pre-check and the separating-axis test with the next frame's displacement and the impact
  transition), then time costs, arrivals, the minimum gap and collisions;
* the abstraction's cells (:func:`~narrow_road.scenario.abstraction.cells`, the pilot's view
  :func:`~narrow_road.scenario.abstraction.predicted_cells` / :func:`~narrow_road.scenario.abstraction.stop_cells`)
  and its history (previous cells one grid step ago);
* the scripted drivers (yielder, pusher, tom, mixed: their perception with reaction delay and noise, and
  their rules) and the grid drivers (any grid Policy through a batched :class:`BatchPilot`).

Random draws: each env has the generators the single env has (``np_random`` seeded like
``gym.Env.reset(seed=...)``, the driver's generator drawn from it), and draws from them what the single env
draws: driver parameters at reset (the scripted drivers' one uniform per parameter - and ``mixed``'s member
draw - read for many envs at once, one call per env, the parameters computed for all: the values the
drivers' own ``reset`` computes, ``tests/test_scenario_batched.py`` checks them; a driver class with a reset
of its own resets itself), the perception noise (drawn as one block of standard normals at reset - the same
numbers the single env draws one by one, since nothing else draws from that generator), and a grid policy's
draws through that env's generator (a policy that draws is called env by env; one that never touches its
generator is called once for the whole batch; the default humans, whose every move is one uniform, draw an
episode's uniforms as one block at its reset - the same numbers - and, being conditional models without
history, need no per-env copy: a reset is its uniforms, :meth:`HumansEnsemble.reset_draws`).  The
generators themselves are seeded in bulk (:mod:`.seeding`: the same generators as numpy's ``default_rng``).

:meth:`BatchedScene.compact` keeps a subset of the envs, their episodes going on unchanged (``drive``
shrinks its batch to the last long episodes with it).

Layout and speed: the per-car state is stored car-major (``x.T`` is (2, N)), so a frame's controller and
kinematics run for both cars in one call; blocks that few cars need (a lateral mode, a bay's stop point, the
steering of a car off its lane's centre line, the slip angle of a car that steers) run for those cars only,
picked by flat index, elementwise as before, so the results are the same bits.  Each car's cos / sin of its
heading is kept beside it (recomputed only for the cars whose heading changed), the available manoeuvres
are computed once per state, the abstraction's rings and the perception rings are gathered as flat 1-d
takes, and the default humans' uniforms are drawn ahead at reset (``scripts/bench_scenario.py
--baseline-only`` measures the scene beside an older tree; its docstring has the numbers).  So the state
arrays change only through ``step`` / ``reset_envs`` (writing ``h`` or a mode from outside would leave the
cos / sin cache or the available-manoeuvre memo stale).

Floats agree with highway-env's to rounding (numpy's vectorised transcendental functions and dot
products may differ from the scalar ones in the last bit); discrete results (modes, cells, outcomes)
agree unless a comparison sits exactly on such a bit - ``tests/test_scenario_batched.py`` checks it.
"""
from __future__ import annotations

import copy
import math

import numpy as np

from narrow_road.grid.rules import ADVANCE, AGENT, DOWN, HUMAN, NONE, STAY, UP, GridConfig
from narrow_road.grid.states import state_index
from narrow_road.humans.ensemble import HumansEnsemble, PosedGames
from narrow_road.policy import Observation, Policy, is_batch_independent, shared_copies
from narrow_road.scenario.controller import BAY, ROAD, TO_BAY, TO_ROAD, ControlParams
from narrow_road.scenario.drivers import Driver, DriverError, GridDriver, Mixed, TheoryOfMind, make_driver
from narrow_road.scenario.road import ScenarioConfig
from narrow_road.scenario.batched.seeding import first_integers63, generators

try:        # the ufunc np.clip calls, without its Python wrappers (a few microseconds a call, ~20 a step)
    from numpy._core.umath import clip as _clip
except ImportError:     # numpy < 2
    _clip = np.clip

try:        # numpy's C count of nonzero elements: an any() / flatnonzero() without the Python wrappers (~10 us a call)
    from numpy._core.multiarray import count_nonzero as _count_nonzero
except ImportError:     # numpy < 2
    _count_nonzero = np.count_nonzero


def _any(a: np.ndarray) -> bool:
    """a.any() (the same truth, a few microseconds cheaper: ~170 calls an env step)."""
    return _count_nonzero(a) > 0


def _nz(a: np.ndarray) -> np.ndarray:
    """np.flatnonzero(a) of an array (the indices of its nonzero elements, flat and in order)."""
    return a.reshape(-1).nonzero()[0]


# highway-env's constants (Vehicle, ControlledVehicle; checked against highway-env in the tests)
LENGTH, WIDTH = 5.0, 2.0
DIAGONAL = math.sqrt(LENGTH ** 2 + WIDTH ** 2)
MAX_SPEED, MIN_SPEED = 40.0, -40.0
TAU_HEADING, TAU_LATERAL = 0.2, 0.6
KP_HEADING, KP_LATERAL = 1 / TAU_HEADING, 1 / TAU_LATERAL
MAX_STEERING_ANGLE = np.pi / 3

OUT_RUNNING, OUT_PASSED, OUT_COLLISION, OUT_DEADLOCK, OUT_TIMEOUT = 0, 1, 2, 3, 4
OUTCOME_CODES = ("running", "passed", "collision", "deadlock", "timeout")
FIRST_NAMES = ("", "agent", "human")
KIND_YIELDER, KIND_PUSHER, KIND_TOM, KIND_GRID = 0, 1, 2, 3
_DIR = (-1.0, 1.0)            # agent drives west, human east


def _min4(a: np.ndarray) -> np.ndarray:
    """a.min(-1) over a last axis of 4 (a min is exact: the same values, without a slow short reduction)."""
    return np.minimum(np.minimum(a[..., 0], a[..., 1]), np.minimum(a[..., 2], a[..., 3]))


def _max4(a: np.ndarray) -> np.ndarray:
    return np.maximum(np.maximum(a[..., 0], a[..., 1]), np.maximum(a[..., 2], a[..., 3]))


_PAIR = np.dtype((np.void, 16))


def _pairs(a: np.ndarray) -> np.ndarray:
    """A C-contiguous int64 array whose last axis is 2 as a flat view of 16-byte pairs (a ring's slots or
    an (M, 2) block of cells), so a gather or scatter of cell pairs is one 1-d take or assignment."""
    return a.reshape(-1, 2).view(_PAIR).reshape(-1)


def _wrap_to_pi(x):
    """((x + pi) % 2pi) - pi, numpy's remainder only where x + pi is outside (0, 2pi) (inside, the
    remainder is x + pi itself: the same bits, without the slow float remainder for the rest)."""
    y = x + np.pi
    b = 2 * np.pi
    out_of = ~((y > 0) & (y < b))
    if _any(out_of):
        y[out_of] = y[out_of] % b
    return y - np.pi


def _steering(lat_c, speed, h, h_lane):
    """highway-env's ControlledVehicle.steering_control (lateral position ``lat_c`` in the lane's frame),
    elementwise, for speeds > 0.05 only (where not_zero(speed) is the speed itself)."""
    nz = speed
    heading_cmd = np.arcsin(_clip(-KP_LATERAL * lat_c / nz, -1, 1))
    heading_ref = h_lane + _clip(heading_cmd, -np.pi / 4, np.pi / 4)
    rate = KP_HEADING * _wrap_to_pi(heading_ref - h)
    slip = np.arcsin(_clip(LENGTH / 2 / nz * rate, -1, 1))
    return _clip(np.arctan(2 * np.tan(slip)), -MAX_STEERING_ANGLE, MAX_STEERING_ANGLE)


class _Drew(Exception):
    """A policy touched its generator (so it has to be called env by env with each env's own)."""


class _NoDraw:
    def __getattr__(self, name):
        raise _Drew(name)


_NO_DRAW = _NoDraw()


_KINDS = {"yielder": KIND_YIELDER, "pusher": KIND_PUSHER, "tom": KIND_TOM}
_PLAIN_RESETS = (Driver.reset, TheoryOfMind.reset)   # resets whose draws are one uniform per parameter
_MIX_WEIGHTS = ("w_yielder", "w_pusher", "w_tom")
_DRIVER_DEFAULTS = {"s0": 3.0, "ttc_brake": 1.5, "yield_dist": 60.0, "ttc_yield": 5.0, "patience": 4.0,
                    "v0": np.nan, "prior": 0.5, "rate": 0.0, "threshold": 0.5}


class _Descriptions:
    """Each env's driver description (``Driver.describe()`` of its episode's driver, a new dict per read),
    kept as the driver and described only when read: most batches never read them."""

    def __init__(self, n: int):
        self._drivers: list = [None] * n

    def __setitem__(self, i: int, driver) -> None:
        self._drivers[i] = driver

    def __getitem__(self, i: int) -> dict | None:
        d = self._drivers[i]
        return None if d is None else d.describe()

    def __len__(self) -> int:
        return len(self._drivers)


class _ScriptedDescription:
    """``describe()`` of a scripted driver reset in bulk (:meth:`BatchedScene._reset_drivers_in_bulk`):
    ``Driver.describe()``'s dict from the episode's parameters - tom's belief at its prior, ``mixed``'s
    member's description and its population."""

    __slots__ = ("name", "values", "logit", "mixed")

    def __init__(self, name: str, values: dict, logit: float | None, mixed: bool):
        self.name, self.values, self.logit, self.mixed = name, values, logit, mixed

    def describe(self) -> dict:
        out = {"driver": self.name, **{k: round(v, 4) for k, v in self.values.items()}}
        if self.logit is not None:
            out["belief"] = round(float(1 / (1 + np.exp(-self.logit))), 4)
        if self.mixed:
            out["population"] = "mixed"
        return out


class _SeededGenerator:
    """An env's ``np_random`` not made yet: ``np.random.default_rng(seed)`` after ``drawn`` draws of
    ``integers(2 ** 63)`` (:meth:`BatchedScene.env_generators` makes it when an episode goes on without a
    new seed)."""

    __slots__ = ("seed", "drawn")

    def __init__(self, seed: int):
        self.seed, self.drawn = seed, 0


class _StepSeconds:
    """The little of an env a driver's ``reset`` reads."""

    def __init__(self, step_seconds: float):
        self.step_seconds = step_seconds


def _is_batch_independent(p: Policy) -> bool:
    return is_batch_independent(p)


class _Picked:
    """``items[idx[k]]`` for position k, without building the list (a sequence for act_indices)."""

    __slots__ = ("items", "idx")

    def __init__(self, items: list, idx: np.ndarray):
        self.items, self.idx = items, idx

    def __getitem__(self, k):
        return self.items[self.idx[k]]

    def __len__(self) -> int:
        return len(self.idx)


class PolicyRunner:
    """Calls a grid Policy for a set of envs with the draws the single env would make.

    Modes: ``batched`` (a batch-independent policy that never draws: one call for all envs), ``per-env``
    (a batch-independent policy that draws: one call per env with that env's generator) and ``copies``
    (a policy with per-episode state: a copy per env, reset per episode with that env's generator).  An
    ensemble of humans whose members are conditional models without history (the default ``study``:
    :meth:`HumansEnsemble.reset_draws`) keeps no copies at all: an episode's reset is its uniforms (its
    participant's class, then the moves' uniforms drawn ahead, one ``random`` call), its moves are read from
    the shared tables by class (:class:`~narrow_road.humans.ensemble.PosedGames`)."""

    def __init__(self, proto: Policy, grid: GridConfig, side: int, n: int, max_moves: int = 64):
        self.proto, self.grid, self.side, self.n = proto, grid, side, n
        self.mode = "batched"
        if not _is_batch_independent(proto):
            self.mode = "copies"
        else:
            try:
                copy.deepcopy(proto).reset(grid, side, 1, _NO_DRAW)
            except _Drew:
                self.mode = "copies"
        # a humans model with a batch-1 move from the velocity state index (act_index: GridRoad-v0's path,
        # the same probabilities and the same single draw as act on a batch of one) plays each env's copy
        # through it: microseconds a move instead of a batch-of-one act (100x for the default `study`)
        self.indexed = side == HUMAN and callable(getattr(proto, "act_index", None))
        # an ensemble of humans (the default `study`) moves all its on-table envs at once: act_index's
        # lookup in its members' cumulative tables, vectorised, with each env's one draw
        self.ensemble = None
        self.reset_draws = None         # an ensemble reset from its uniforms alone (no copies): how many
        if self.indexed and self.mode == "copies":
            if isinstance(proto, HumansEnsemble) and type(proto).act_index is HumansEnsemble.act_index:
                self.ensemble = True
                self.member_of = np.full(n, -1, np.int64)
                self.type_of = np.zeros(n, np.int64)
                # an episode's uniforms drawn at its reset from the env's generator, where each move is one
                # draw and nothing else draws from it (HumansEnsemble.draws_one): the same numbers as one
                # rng.random() per move; a block is drawn again from where it ended when used up
                self.ahead = np.zeros(n, bool)
                self.block = max(1, int(max_moves))
                self.uniforms = np.zeros((n, self.block))
                self.next_u = np.zeros(n, np.int64)
                if type(proto).reset is HumansEnsemble.reset:
                    self.reset_draws = proto.reset_draws(grid)
        # per-env copies made once (sharing the model's per-board tables), reset with the env's generator
        # at each of its episodes - as GridRoad-v0's vector env keeps its humans; none for an ensemble
        # reset from its uniforms (one scratch copy posed as each game where act_index needs a game)
        self.copies: list[Policy | None] | None = None
        if self.reset_draws is not None:
            self.scratch = shared_copies(proto, 1)[0]
            self.scratch.reset(grid, side, 1, np.random.default_rng(0))
        elif self.mode == "copies":
            self.copies = shared_copies(proto, n)
        else:
            self.copies = [None] * n
        if self.mode != "copies":
            proto.reset(grid, side, 1, _NO_DRAW)

    def reset_env(self, i: int, rng: np.random.Generator) -> None:
        self.reset_envs(np.array([i]), {i: rng})

    def reset_envs(self, idx: np.ndarray, rngs) -> None:
        """A new episode in envs ``idx`` (``rngs[i]``: env i's generator), drawing what the policy's reset
        (and the uniforms drawn ahead) draws from each env's generator, in that order."""
        if self.mode != "copies":
            return
        idx = np.asarray(idx, np.int64).reshape(-1)
        if self.reset_draws is not None:     # the whole reset is uniforms: one call per env
            D, B = self.reset_draws, self.block
            u = np.empty((len(idx), D + B))
            for k, i in enumerate(idx.tolist()):
                u[k] = rngs[i].random(D + B)
            self.member_of[idx], self.type_of[idx] = self.proto.classes_of(u[:, :D])
            self.ahead[idx] = True
            self.uniforms[idx] = u[:, D:]
            self.next_u[idx] = 0
            return
        for i in idx.tolist():
            rng = rngs[i]
            c = self.copies[i]
            c.reset(self.grid, self.side, 1, rng)
            if self.ensemble is not None:        # the member (and its type) this episode plays
                self.member_of[i], self.type_of[i] = c.game_class()
                self.ahead[i] = c.draws_one()
                if self.ahead[i]:
                    self.uniforms[i] = rng.random(self.block)
                    self.next_u[i] = 0

    def compact(self, keep: np.ndarray) -> None:
        """Keep only the envs ``keep`` (in that order): env k is env ``keep[k]`` from now on."""
        self.n = len(keep)
        if self.copies is not None:
            self.copies = [self.copies[i] for i in keep.tolist()]
        if self.ensemble is not None:
            for name in ("member_of", "type_of", "ahead", "uniforms", "next_u"):
                setattr(self, name, getattr(self, name)[keep])

    def _games(self, k: np.ndarray):
        if self.copies is None:
            return PosedGames(self.scratch, self.member_of[k], self.type_of[k])
        return _Picked(self.copies, k)

    def _ensemble_act(self, idx: np.ndarray, vi: np.ndarray, t: np.ndarray, rngs) -> np.ndarray:
        """HumansEnsemble.act_index for envs idx at once (:meth:`HumansEnsemble.act_indices`): the envs
        whose uniforms were drawn ahead with them, the others with their generators."""
        ahead = self.ahead[idx]
        if ahead.all():
            return self._act_indices(idx, vi, t, rngs, True)
        out = np.empty(len(idx), np.int64)
        for sel, drawn in ((ahead, True), (~ahead, False)):
            if _any(sel):
                out[sel] = self._act_indices(idx[sel], vi[sel], t[sel], rngs, drawn)
        return out

    def _act_indices(self, k: np.ndarray, vi: np.ndarray, t: np.ndarray, rngs, drawn: bool) -> np.ndarray:
        draws = None
        if drawn:
            for i in k[self.next_u[k] >= self.block].tolist():   # a long episode: the next block
                self.uniforms[i] = rngs[i].random(self.block)
                self.next_u[i] = 0
            draws = self.uniforms[k, self.next_u[k]]
            self.next_u[k] += 1
        return HumansEnsemble.act_indices(self._games(k), self.member_of[k], self.type_of[k], vi, t,
                                          _Picked(rngs, k), draws)
    def act(self, idx: np.ndarray, me, other, me_prev, other_prev, t, rngs) -> np.ndarray:
        g, side = self.grid, self.side
        if self.mode == "batched":
            obs = Observation(g, side, me, other, me_prev, other_prev, t, np.ones(len(idx), bool))
            try:
                return np.asarray(self.proto.act(obs, _NO_DRAW), dtype=np.int64).reshape(len(idx))
            except _Drew:
                self.mode = "per-env"
        out = np.empty(len(idx), np.int64)
        if self.ensemble is not None:
            vi = np.asarray(state_index(g, other, me, other_prev, me_prev, velocity=True), np.int64)
            return self._ensemble_act(idx, vi, np.asarray(t, np.int64), rngs)
        if self.indexed:
            vi = state_index(g, other, me, other_prev, me_prev, velocity=True).tolist()
            tl = np.asarray(t).tolist()
            for j, i in enumerate(idx.tolist()):
                p = self.copies[i] if self.mode == "copies" else self.proto
                out[j] = p.act_index(vi[j], tl[j], rngs[i])
            return out
        one = np.ones(1, bool)
        for j, i in enumerate(idx.tolist()):
            p = self.copies[i] if self.mode == "copies" else self.proto
            obs = Observation(g, side, me[j:j + 1], other[j:j + 1], me_prev[j:j + 1], other_prev[j:j + 1],
                              t[j:j + 1], one)
            out[j] = int(np.asarray(p.act(obs, rngs[i]))[0])
        return out


class BatchPilot:
    """:class:`~narrow_road.scenario.pilot.GridPilot` for one side of N envs."""

    def __init__(self, scene: "BatchedScene", side: int, runner: PolicyRunner | None):
        self.scene, self.side, self.runner = scene, side, runner
        n = scene.n
        self.action = np.full(n, -1, np.int64)
        self.key = np.full((13, n), -(10 ** 6), np.int64)     # the last decision's pilot_key (rows x envs)
        self.last_time = np.full(n, -np.inf)
        self.epochs = np.zeros(n, np.int64)

    def reset_envs(self, idx: np.ndarray, rngs) -> None:
        self.action[idx] = -1
        self.key[:, idx] = -(10 ** 6)
        self.last_time[idx] = -np.inf
        self.epochs[idx] = 0
        if self.runner is not None:
            self.runner.reset_envs(idx, rngs)

    def compact(self, keep: np.ndarray) -> None:
        """Keep only the envs ``keep`` (in that order), as :meth:`BatchedScene.compact` (which calls this)."""
        self.action, self.last_time, self.epochs = self.action[keep], self.last_time[keep], self.epochs[keep]
        self.key = np.ascontiguousarray(self.key[:, keep])
        if self.runner is not None:
            self.runner.compact(keep)

    def pending(self, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(actions, epoch mask, key) for the envs in ``mask``: the held or automatic manoeuvre, and
        which envs need a decision now (their entry in ``actions`` is the held one, -1 if none)."""
        sc, s = self.scene, self.side
        g = sc.grid
        cur = sc.cur_cells()
        me = cur[:, s]
        other_gone = sc.arrived[:, HUMAN] if s == AGENT else np.zeros(sc.n, bool)
        done_col = (g.col[me] == g.col[g.goal[s]]) | other_gone
        auto = mask & done_col
        act = self.action.copy()
        act[auto] = np.where(g.row[me[auto]] == 0, ADVANCE, UP)
        self.action[auto] = act[auto]
        rest = mask & ~done_col
        key = sc.pilot_key(s)
        avail = sc.available(s)
        held = self.action >= 0
        held_ok = held & avail[np.arange(sc.n), np.maximum(self.action, 0)]
        moving = (sc.mode[:, s] == TO_BAY) | (sc.mode[:, s] == TO_ROAD)
        keep = rest & held_ok & moving
        ask = rest & ~keep
        changed = (key != self.key).any(axis=0)
        epoch = ask & (changed | ~held_ok | (sc.time - self.last_time >= sc.cfg.grid_step - 1e-9))
        return act, epoch, key

    def commit(self, epoch: np.ndarray, key: np.ndarray, actions: np.ndarray, idx: np.ndarray | None = None) -> None:
        """Hold ``actions`` in the envs of ``epoch`` (``idx``: its indices, if known) from their key."""
        if idx is None:
            idx = _nz(epoch)
        self.action[idx] = actions
        self.key[:, idx] = key[:, idx]          # (a gather of the deciding envs: not a masked copy of all 13 rows)
        self.last_time[idx] = self.scene.time[idx]
        self.epochs[idx] += 1

    def decide(self, mask: np.ndarray, rngs) -> tuple[np.ndarray, np.ndarray]:
        """(manoeuvre, epoch) for every env in ``mask`` (others: -1), asking the policy where needed."""
        act, epoch, key = self.pending(mask)
        idx = _nz(epoch)
        if len(idx):
            obs = self.scene.grid_obs(self.side, idx)
            a = self.runner.act(idx, *obs, rngs)
            self.commit(epoch, key, a, idx)
            act[idx] = a
        act = np.where(mask, np.where(epoch, self.action, act), -1)
        return act, epoch


class BatchedScene:
    """N envs of the continuous road (see the module doc); ``reset_envs``, ``step``, ``observe``."""

    def __init__(self, n: int, cfg: ScenarioConfig, driver: str = "pusher", driver_params: dict | None = None,
                 *, ego_cruise: float | None = None, action: str = "manoeuvre", frames: int = 5, dt: float = 0.1,
                 step_reward: float = -1.0, arrival_reward: float = 30.0, collision_reward: float = -100.0,
                 params: ControlParams | None = None):
        if n < 1:
            raise ValueError(f"BatchedScene needs n >= 1 envs, got {n!r}")
        self.n, self.cfg = int(n), cfg
        self.grid = cfg.grid_config()
        self.frames, self.dt = int(frames), float(dt)
        self.step_seconds = self.frames * self.dt
        self.action_kind = action
        self.p = params or ControlParams()
        self.rewards = (float(step_reward), float(arrival_reward), float(collision_reward))
        self.ego_cruise = ego_cruise
        self.driver_spec, self.driver_params = driver, dict(driver_params or {})
        proto = make_driver(driver, self.driver_params, self.grid)
        self.grid_driver = isinstance(proto, GridDriver)
        self.driver_name = proto.name
        g = self.grid
        self.half_off = cfg.bay_offset / 2
        self.L = float(cfg.road_length)
        K = len(cfg.bays)
        self.K = K
        L = self.L
        # bay intervals in progress coordinates per side
        self.bays_p = np.zeros((2, max(K, 1), 2))
        for s in (AGENT, HUMAN):
            for k, (b0, ln) in enumerate(cfg.bays):
                self.bays_p[s, k] = (b0, b0 + ln) if _DIR[s] > 0 else (L - b0 - ln, L - b0)
        self.stop_p = self.bays_p[:, :, 1] - LENGTH / 2 - self.p.exit_margin          # (2, K)
        self.bay_cols = [np.asarray(cfg.bay_columns(k), np.int64) for k in range(K)]
        self._dir2 = np.array(_DIR)[:, None]                  # (2, 1) per-car constants of the frame loop
        self._h_lane2 = np.array([np.pi, 0.0])[:, None]
        self._sgn_flat = np.repeat(self._dir2, self.n, axis=1)      # (2, N): the same, per car
        self._lane_flat = np.repeat(self._h_lane2, self.n, axis=1)
        self._goal2 = (cfg.goal_x(AGENT), cfg.goal_x(HUMAN))
        self.lag = max(1, int(round(cfg.grid_step / self.step_seconds)))
        self.look = cfg.lookahead > 0 or cfg.view != "cells"
        self.max_steps = int(math.ceil(cfg.time_limit / self.step_seconds)) + 2
        N = self.n
        f = lambda *shape: np.zeros((N, *shape))            # noqa: E731

        def cars(fill=0.0, dtype=float):
            """(N, 2) per-car state stored car-major: ``a[:, s]`` (and ``a.T``, the (2, N) array the frame
            loop works on) is one contiguous row per car."""
            return np.full((2, N), fill, dtype).T
        self.x, self.y, self.h, self.v = cars(), cars(), cars(), cars()
        # cos / sin of each car's heading, kept with h (a heading changes only while its car steers, so the
        # few that changed are recomputed after a frame - np.cos elementwise, the same bits as on all N)
        self.cos_h, self.sin_h = cars(1.0), cars()
        self.acc, self.steer = cars(), cars()                # the last commanded action (after highway's clip)
        self.impact = np.zeros((2, 2, N)).transpose(2, 0, 1)  # (N, car, xy), stored (car, xy, N)
        self.has_impact = cars(False, bool)
        self.crashed_car = cars(False, bool)
        self.arrived = cars(False, bool)
        self.arrival_time = cars(np.nan)
        self.mode = cars(0, np.int64)
        self.bay = cars(-1, np.int64)
        self.man = cars(ADVANCE, np.int64)
        self.deferred = cars(False, bool)
        self.braking = cars(False, bool)
        self.envelope = cars(False, bool)
        self.cruise = cars()
        self.raw = f(2)                                      # ego's continuous (acc, steering)
        self.time = f()
        self.steps = np.zeros(N, np.int64)
        self.scores = cars()
        self.outcome = np.zeros(N, np.int64)
        self.crashed = np.zeros(N, bool)
        self.min_gap = np.full(N, np.inf)
        self.first = np.zeros(N, np.int64)
        self.done = np.ones(N, bool)
        self.exec_ego = np.ones(N, np.int64)
        self.exec_human = np.ones(N, np.int64)     # the human's last executed manoeuvre (1 before any)
        self.unav_ego = np.zeros(N, bool)
        # abstraction history: (N, lag + 1, 2) rings of cells, views
        self.hist = np.zeros((N, self.lag + 1, 2), np.int64)
        self.hist_pred = np.zeros_like(self.hist)
        self.hist_own = np.zeros_like(self.hist)
        self.count = np.zeros(N, np.int64)
        self._ring_base = np.arange(N) * (self.lag + 1)     # each env's first slot in a ring's flat pairs
        self._ab_version = 0                    # bumped by every change of the rings (keys _state's cache)
        self._state_cache: dict = {}
        self._avail: list = [None, None]         # _reach's memo per side
        self.ab_time = f()
        # generators
        self.np_random: list = [None] * N        # Generator, _SeededGenerator (not made yet) or None: env_generators
        self.rngs: list[np.random.Generator | None] = [None] * N
        # scripted drivers
        self.kind = np.zeros(N, np.int64)
        self.dv = {k: f() for k in ("reaction", "noise", "v0", "ttc_brake", "s0", "yield_dist", "ttc_yield",
                                   "patience", "prior", "rate", "threshold")}
        self.delay = np.zeros(N, np.int64)
        self.wait = f()
        self.logit = f()
        self.zs = np.zeros((N, 2 * self.max_steps + 4))
        self.zi = np.zeros(N, np.int64)
        self.mem_len = 1
        self.mem = np.zeros((N, 1, 13))
        self.mem_count = np.zeros(N, np.int64)
        self.descriptions = _Descriptions(N)    # each env's driver description (dict), made when read
        self.human_pilot = None
        if self.grid_driver:
            self.human_pilot = BatchPilot(self, HUMAN, PolicyRunner(proto.policy, g, HUMAN, N, self.max_steps))
        self._proto_driver = proto

    # --- reset ------------------------------------------------------------------------------------
    def seed_envs(self, idx, seeds) -> None:
        """Seed envs like ``gym.Env.reset(seed=...)`` (None: keep the env's generator): gymnasium's
        ``seeding.np_random`` - a PCG64 generator on the seed's SeedSequence - without importing
        gymnasium (~0.2 s; ``tests/test_scenario_batched.py`` checks the two give the same generator), the
        seed sequences of many envs mixed at once (:func:`.seeding.generators`: the same generators)."""
        todo, given = [], []
        for i, s in zip(np.asarray(idx).tolist(), seeds):
            if s is not None and int(s) < 0:
                raise ValueError(f"Seed must be greater or equal to zero, actual value: {s}")
            if s is not None:
                todo.append(i)
                given.append(int(s))
            elif self.np_random[i] is None:
                self.np_random[i] = np.random.Generator(np.random.PCG64(np.random.SeedSequence(None)))
        for i, s in zip(todo, given):       # made when first needed (most episodes only need its first draw)
            self.np_random[i] = _SeededGenerator(s)

    def env_generators(self, il: list) -> list:
        """The np_random generators of envs ``il``, made (in bulk) where still a :class:`_SeededGenerator`
        and moved past the draws it stands for."""
        todo = [i for i in il if type(self.np_random[i]) is _SeededGenerator]
        if todo:
            for i, g in zip(todo, generators([self.np_random[i].seed for i in todo])):
                for _ in range(self.np_random[i].drawn):
                    g.integers(2 ** 63)
                self.np_random[i] = g
        return [self.np_random[i] for i in il]

    def reset_envs(self, idx, seeds=None) -> None:
        """Start new episodes in envs ``idx`` (seeds per env as ``reset(seed=...)``, None: go on)."""
        idx = np.asarray(idx, np.int64).reshape(-1)
        if len(idx) == 0:
            return
        self.seed_envs(idx, [None] * len(idx) if seeds is None else seeds)
        cfg, p = self.cfg, self.p
        self._avail = [None, None]
        il = idx.tolist()
        # the driver's generator from the env's first (or next) draw: a freshly seeded env's first draw is
        # computed from its seed (first_integers63: the same number), its generator made only if it goes on
        draw = [None] * len(il)
        fresh = [q for q, i in enumerate(il)
                 if type(self.np_random[i]) is _SeededGenerator and self.np_random[i].drawn == 0]
        if fresh:
            for q, v in zip(fresh, first_integers63([self.np_random[il[q]].seed for q in fresh])):
                draw[q] = v
                self.np_random[il[q]].drawn = 1
        if len(fresh) < len(il):
            rest = [q for q in range(len(il)) if draw[q] is None]
            for q, g in zip(rest, self.env_generators([il[q] for q in rest])):
                draw[q] = int(g.integers(2 ** 63))
        for i, g in zip(il, generators(draw)):
            self.rngs[i] = g
        ego_v = float(self.ego_cruise or cfg.speed_limit)
        self.x[idx] = (cfg.start_x(AGENT), cfg.start_x(HUMAN))
        self.y[idx] = 0.0
        self.h[idx] = (np.pi, 0.0)
        self.cos_h[idx] = np.cos(self.h[idx])
        self.sin_h[idx] = np.sin(self.h[idx])
        self.v[idx] = (ego_v, cfg.speed_limit)
        self.acc[idx] = 0.0
        self.steer[idx] = 0.0
        self.impact[idx] = 0.0
        self.has_impact[idx] = False
        self.crashed_car[idx] = False
        self.arrived[idx] = False
        self.arrival_time[idx] = np.nan
        self.mode[idx] = ROAD
        self.bay[idx] = -1
        self.man[idx] = ADVANCE
        self.deferred[idx] = False
        self.braking[idx] = False
        self.cruise[idx, AGENT] = min(ego_v, cfg.speed_limit * 1.2)
        self.cruise[idx, HUMAN] = float(cfg.speed_limit)
        self.envelope[idx, AGENT] = bool(cfg.envelope)
        self.envelope[idx, HUMAN] = bool(cfg.envelope and self.grid_driver)
        self.raw[idx] = 0.0
        self.time[idx] = 0.0
        self.steps[idx] = 0
        self.scores[idx] = 0.0
        self.outcome[idx] = OUT_RUNNING
        self.crashed[idx] = False
        self.min_gap[idx] = np.inf
        self.first[idx] = 0
        self.done[idx] = False
        self.exec_ego[idx] = 1
        self.exec_human[idx] = 1
        self.unav_ego[idx] = False
        # abstraction after reset
        self.count[idx] = 0
        self._ab_version += 1
        self._ab_update(idx)
        # the driver (draws from the env's generator in the single env's order)
        if self.grid_driver:
            self.kind[idx] = KIND_GRID
            self.human_pilot.reset_envs(idx, self.rngs)
            for i in idx.tolist():
                self.descriptions[i] = self._proto_driver
            return
        plan = self._scripted_plan()
        if plan is None:
            kinds, dvals, delays, toms, cruising = self._reset_driver_objects(idx)
        else:
            kinds, dvals, delays, toms, cruising = self._reset_drivers_in_bulk(idx, plan)
        names = tuple(self.dv)
        self.kind[idx] = kinds
        table = np.array(dvals, dtype=float).reshape(len(idx), len(names))
        for c, k in enumerate(names):
            self.dv[k][idx] = table[:, c]
        self.delay[idx] = delays
        need_mem = max(delays) + 1 > self.mem_len
        self.wait[idx] = 0.0
        self.zi[idx] = 0
        if toms:
            ti, tl = zip(*toms)
            self.logit[list(ti)] = tl
        if cruising:
            ci, cv = zip(*cruising)
            self.cruise[list(ci), HUMAN] = cv
            self.v[list(ci), HUMAN] = cv
        if need_mem:                       # grow the perception rings, keeping what running envs hold
            size = int(self.delay.max()) + 1
            mem = np.zeros((self.n, size, 13))
            r = np.arange(self.n)
            for back in range(self.mem_len):
                a = self.mem_count - 1 - back
                ok = a >= 0
                mem[r[ok], a[ok] % size] = self.mem[r[ok], a[ok] % self.mem_len]
            self.mem, self.mem_len = mem, size
        self.mem_count[idx] = 0

    def _reset_driver_objects(self, idx: np.ndarray):
        """The scripted drivers' resets env by env, by the drivers themselves (``Driver.reset`` with each
        env's generator): (kinds, parameter rows, delays, (env, logit) of the toms, (env, cruise))."""
        fake = _StepSeconds(self.step_seconds)
        kinds, dvals, delays, toms, cruising = [], [], [], [], []
        names = tuple(self.dv)
        for i in idx.tolist():
            drv = make_driver(self.driver_spec, self.driver_params, self.grid)
            rng = self.rngs[i]
            drv.reset(fake, HUMAN, rng)
            self.descriptions[i] = drv             # described when asked (drive's rows)
            m = drv.member if isinstance(drv, Mixed) else drv
            kinds.append(_KINDS[m.name])
            vals = m.values
            dvals.append([vals.get(k, _DRIVER_DEFAULTS.get(k, 0.0)) for k in names])
            delays.append(m._delay)
            if m.name == "tom":
                toms.append((i, m.logit))
            v0 = drv.cruise
            if v0 is not None:
                cruising.append((i, float(v0)))
            if vals["noise"] > 0:
                self.zs[i] = rng.standard_normal(self.zs.shape[1])
        return kinds, dvals, delays, toms, cruising

    def _scripted_plan(self):
        """What a scripted driver's reset draws, for :meth:`_reset_drivers_in_bulk`: per kind (name, keys,
        low, range, fixed columns and values), and for ``mixed`` its own draws and its members' - or None
        where a reset is not this (a driver class with a reset of its own): then the drivers reset
        themselves (:meth:`_reset_driver_objects`)."""
        if "_plan" in self.__dict__:
            return self._plan
        proto = self._proto_driver

        def kind_plan(d):
            if type(d).reset not in _PLAIN_RESETS or d.name not in _KINDS:
                return None
            keys = list(d.ranges)
            lo = np.array([d.ranges[k][0] for k in keys], float)
            hi = np.array([d.ranges[k][1] for k in keys], float)
            cols = [c for c, k in enumerate(keys) if k in d.fixed]
            return (d.name, keys, lo, hi - lo, cols, [float(d.fixed[keys[c]]) for c in cols])
        plan = None
        if isinstance(proto, Mixed):
            if type(proto).reset is Mixed.reset and type(proto).MEMBERS is Mixed.MEMBERS:
                keys = list(proto.ranges)
                lo = np.array([proto.ranges[k][0] for k in keys], float)
                hi = np.array([proto.ranges[k][1] for k in keys], float)
                cols = [c for c, k in enumerate(keys) if k in proto.fixed]
                own = ("mixed", keys, lo, hi - lo, cols, [float(proto.fixed[keys[c]]) for c in cols])
                members = [kind_plan(M()) for M in Mixed.MEMBERS]
                if all(m is not None for m in members) and all(k in keys for k in _MIX_WEIGHTS) and \
                        [m[0] for m in members] == ["yielder", "pusher", "tom"]:
                    plan = ("mixed", own, members)
        else:
            one = kind_plan(proto)
            if one is not None:
                plan = ("one", one)
        self._plan = plan
        return plan

    @staticmethod
    def _values(kp, U: np.ndarray) -> np.ndarray:
        """``rng.uniform(lo, hi)`` for each key of a kind plan from its uniforms U (M, keys) - numpy's
        ``lo + (hi - lo) * u`` - with the fixed parameters put in (a fixed key still draws its uniform)."""
        V = kp[2] + kp[3] * U
        if kp[4]:
            V[:, kp[4]] = kp[5]
        return V

    def _reset_drivers_in_bulk(self, idx: np.ndarray, plan):
        """:meth:`_reset_driver_objects`' results without the driver objects: each env draws what its
        driver's reset draws from its generator (one uniform per parameter; ``mixed``: its own, one for the
        member - ``Generator.choice``'s cumulative weights - then the member's), read in one call per
        draw block, the parameters computed for all envs at once; each env's description is made from
        them when read (:class:`_ScriptedDescription`: ``Driver.describe()``'s dict)."""
        il = idx.tolist()
        M = len(il)
        rngs = self.rngs
        if plan[0] == "one":
            kp = plan[1]
            U = np.empty((M, len(kp[1])))
            for q, i in enumerate(il):
                U[q] = rngs[i].random(len(kp[1]))
            member = np.zeros(M, np.int64)
            plans = [kp]
            rows = [self._values(kp, U)]
            mixed = None
        else:
            own, plans = plan[1], plan[2]
            K = len(own[1])
            U = np.empty((M, K + 1))
            for q, i in enumerate(il):
                U[q] = rngs[i].random(K + 1)            # the mixture's parameters, then its member's draw
            mixed = self._values(own, U[:, :K])
            w = mixed[:, [own[1].index(k) for k in _MIX_WEIGHTS]]
            tot = w.sum(axis=1)
            if _any(tot <= 0):
                raise DriverError("driver 'mixed' needs a positive weight (w_yielder, w_pusher, w_tom)")
            cdf = np.cumsum(w / tot[:, None], axis=1)   # Generator.choice(3, p=w / w.sum())
            cdf /= cdf[:, -1:]
            member = np.count_nonzero(cdf <= U[:, K:], axis=1)
            rows = []
            for j, kp in enumerate(plans):
                sel = _nz(member == j)
                Um = np.empty((len(sel), len(kp[1])))
                for q, k in enumerate(sel.tolist()):
                    Um[q] = rngs[il[k]].random(len(kp[1]))
                rows.append((sel, self._values(kp, Um)))
        names = tuple(self.dv)
        dtab = np.empty((M, len(names)))
        kinds = np.empty(M, np.int64)
        toms, cruising = [], []
        parts = [(np.arange(M), rows[0])] if mixed is None else rows
        vals_of: list = [None] * M
        for j, (sel, V) in enumerate(parts):
            kp = plans[j] if mixed is not None else plans[0]
            name, keys = kp[0], kp[1]
            kinds[sel] = _KINDS[name]
            for c, k in enumerate(names):
                dtab[sel, c] = V[:, keys.index(k)] if k in keys else _DRIVER_DEFAULTS.get(k, 0.0)
            for q, vrow in zip(sel.tolist(), V.tolist()):
                vals_of[q] = (name, keys, vrow)
        delays = []
        step_s = self.step_seconds
        for q, i in enumerate(il):
            name, keys, vrow = vals_of[q]
            vals = dict(zip(keys, vrow))
            delays.append(max(0, int(round(vals["reaction"] / step_s))))
            logit = None
            if name == "tom":               # TheoryOfMind.reset's prior logit
                pr = float(np.clip(vals["prior"], 1e-3, 1 - 1e-3))
                logit = float(np.log(pr / (1 - pr)))
                toms.append((i, logit))
            v0 = vals.get("v0")
            if v0 is not None:
                cruising.append((i, float(v0)))
            self.descriptions[i] = _ScriptedDescription(name, vals, logit, mixed is not None)
            if vals["noise"] > 0:
                self.zs[i] = rngs[i].standard_normal(self.zs.shape[1])
        return kinds.tolist(), dtab, delays, toms, cruising

    # per-env state by layout (compact keeps these; a new per-env attribute belongs in one of them)
    _CAR_MAJOR = ("x", "y", "h", "v", "cos_h", "sin_h", "acc", "steer", "has_impact", "crashed_car", "arrived",
                  "arrival_time", "mode", "bay", "man", "deferred", "braking", "envelope", "cruise", "scores")
    _ENV_ROWS = ("raw", "time", "steps", "outcome", "crashed", "min_gap", "first", "done", "exec_ego",
                 "exec_human", "unav_ego", "hist", "hist_pred", "hist_own", "count", "ab_time", "kind", "delay",
                 "wait", "logit", "zs", "zi", "mem", "mem_count", "last_term", "last_trunc")

    def compact(self, keep) -> None:
        """Keep only the envs ``keep`` (distinct indices, in that order): env k is env ``keep[k]`` from now on,
        its episode going on as before (every per-env array, generator, driver and pilot taken along, in
        the same layouts).  ``drive`` shrinks its batch this way once few of its episodes still run."""
        keep = np.asarray(keep, np.int64).reshape(-1)
        if len(keep) == 0:
            raise ValueError("compact needs at least one env to keep")
        N = len(keep)
        for name in self._CAR_MAJOR:            # (N, 2) views of (2, N) rows: stay car-major
            setattr(self, name, np.ascontiguousarray(getattr(self, name).T[:, keep]).T)
        for name in self._ENV_ROWS:
            a = getattr(self, name, None)
            if a is not None:
                setattr(self, name, np.ascontiguousarray(a[keep]))
        self.impact = np.ascontiguousarray(self.impact.transpose(1, 2, 0)[:, :, keep]).transpose(2, 0, 1)
        self.dv = {k: v[keep] for k, v in self.dv.items()}
        kl = keep.tolist()
        self.np_random = [self.np_random[i] for i in kl]
        self.rngs = [self.rngs[i] for i in kl]
        d = _Descriptions(N)
        d._drivers = [self.descriptions._drivers[i] for i in kl]
        self.descriptions = d
        self.n = N
        self._sgn_flat = np.repeat(self._dir2, N, axis=1)
        self._lane_flat = np.repeat(self._h_lane2, N, axis=1)
        self._ring_base = np.arange(N) * (self.lag + 1)
        self._ab_version += 1
        self._state_cache = {}
        self._avail = [None, None]
        if self.human_pilot is not None:
            self.human_pilot.compact(keep)

    # --- geometry helpers -------------------------------------------------------------------------
    def progress(self, s: int, x):
        return x if _DIR[s] > 0 else self.L - x

    def _present(self, s: int) -> np.ndarray:
        """Whether the *other* car of side s is on the road (not arrived)."""
        return ~self.arrived[:, 1 - s]

    def bay_stop(self, s: int, k: np.ndarray) -> np.ndarray:
        """Controller.bay_stop_p for side s and bay index k (N,) (k >= 0 where used)."""
        kk = np.maximum(k, 0)
        stop = self.stop_p[s, kk]
        o = 1 - s
        p_me = self.progress(s, self.x[:, s])
        po = self.progress(s, self.x[:, o])
        p0, p1 = self.bays_p[s, kk, 0], self.bays_p[s, kk, 1]
        cand = (self.envelope[:, s] & self._present(s) & (self.y[:, o] > self.half_off) & (po > p_me)
                & (p0 - LENGTH <= po) & (po <= p1 + LENGTH))
        alt = po - (LENGTH + LENGTH) / 2 - self.p.margin - self.p.exit_margin
        return np.where(cand, np.minimum(stop, alt), stop)

    def pull_over_distance(self, speed):
        p = self.p
        v_in = np.minimum(np.maximum(speed, 0.0), p.v_bay)
        slow = np.maximum(speed - p.v_bay, 0.0) * (speed + p.v_bay) / 2 / p.b_max
        return slow + np.maximum(v_in, 2.5) * 1.3 + v_in ** 2 / (2 * p.b_comf)

    def down_reachable(self, s: int) -> np.ndarray:
        out = np.full(self.n, -1, np.int64)
        pos = self.progress(s, self.x[:, s])
        need = self.pull_over_distance(np.maximum(self.v[:, s], 0.0))
        on_road = self.mode[:, s] == ROAD
        for k in range(self.K):
            kk = np.full(self.n, k)
            ok = on_road & (out < 0) & (self.bays_p[s, k, 0] - 1.5 <= pos) & (pos + need <= self.bay_stop(s, kk))
            out[ok] = k
        return out

    def available(self, s: int) -> np.ndarray:
        """(N, 4) bool: side s's available manoeuvres (read-only: kept until the cars or modes change)."""
        return self._reach(s)[0]

    def _reach(self, s: int) -> tuple[np.ndarray, np.ndarray | None]:
        """(available(s), down_reachable(s) or None without bays), computed once per state: the memo is
        dropped by every change of the cars or the modes (a frame, an ``apply``, a reset)."""
        hit = self._avail[s]
        if hit is not None:
            return hit
        mode = self.mode[:, s]
        m = np.zeros((self.n, 4), bool)
        m[:, STAY] = True
        m[:, ADVANCE] = mode != BAY
        lat = (mode == TO_BAY) | (mode == BAY) | (mode == TO_ROAD)
        reach = self.down_reachable(s) if self.K else None
        m[:, DOWN] = np.where(mode == ROAD, reach >= 0, lat) if self.K else lat
        m[:, UP] = lat
        m.flags.writeable = False
        self._avail[s] = (m, reach)
        return m, reach

    def envelope_speed(self, gap, vo):
        b, room = self.p.b_comf, gap - self.p.margin
        root = np.sqrt(np.maximum(vo * vo + 2 * b * room, 0.0))
        return np.where(room <= 0, 0.0, np.where(vo < 0, -(-vo) + root, root))

    def clear_distance(self, towards):
        p = self.p
        v = np.maximum(towards, 0.0)
        return np.maximum(v * p.t_out + v * v / (2 * p.b_comf) + p.v_bay ** 2 / (2 * p.b_comf) + p.margin,
                          p.clear_min)

    def road_clear(self, s: int, factor: float = 1.0, idx: np.ndarray | None = None) -> np.ndarray:
        """Controller.road_clear for side s in every env, or in envs ``idx`` only (elementwise: the same
        values; the callers need it for the few envs holding or deferring a move)."""
        o, d = 1 - s, _DIR[s]
        X, Y, V, C, MODE, ARR = ((self.x, self.y, self.v, self.cos_h, self.mode, self.arrived) if idx is None else
                                 (self.x[idx], self.y[idx], self.v[idx], self.cos_h[idx], self.mode[idx],
                                  self.arrived[idx]))
        dx = d * (X[:, o] - X[:, s])
        half = (LENGTH + LENGTH) / 2
        in_bay = Y[:, o] > self.half_off
        other_mode = MODE[:, o]
        skip = (dx < -half - 1.0) | (in_bay & ((other_mode == BAY) | (other_mode == TO_BAY)))
        level = np.abs(dx) < half + 1.0
        towards = -d * (V[:, o] * C[:, o])
        near = dx - half < factor * self.clear_distance(towards)
        blocked = ~ARR[:, o] & ~skip & (level | near)
        return ~blocked

    def _and_clear(self, mask: np.ndarray, s: int, factor: float = 1.0, negate: bool = False) -> None:
        """mask &= road_clear(s, factor) (``negate``: &= ~road_clear), computed where mask holds only."""
        i = _nz(mask)
        if len(i):
            c = self.road_clear(s, factor, i)
            mask[i] = ~c if negate else c

    # --- decisions --------------------------------------------------------------------------------
    def apply(self, s: int, man: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Controller.apply for side s where ``mask``; returns (executed, unavailable)."""
        man = np.where(mask, man, STAY).astype(np.int64)
        avail = self.available(s)[np.arange(self.n), man]
        unav = mask & ~avail
        mode = self.mode[:, s]
        ok = mask & avail
        leaving = ((man == UP) & ((mode == TO_BAY) | (mode == BAY))) | ((man == ADVANCE) & (mode == TO_BAY))
        hold = ok & leaving & self.envelope[:, s]
        if _any(hold):
            self._and_clear(hold, s, negate=True)
        rest = ok & ~hold
        c1 = rest & (man == DOWN) & (mode == ROAD)
        c2 = rest & ~c1 & (man == UP) & ((mode == TO_BAY) | (mode == BAY))
        c3 = rest & ~c1 & ~c2 & (man == DOWN) & (mode == TO_ROAD)
        c4 = rest & ~c1 & ~c2 & ~c3 & (man == STAY) & (mode == TO_ROAD) & (self.y[:, s] > self.half_off)
        c5 = rest & ~c1 & ~c2 & ~c3 & ~c4 & (man == ADVANCE) & (mode == TO_BAY)
        if _any(c1):
            self.bay[c1, s] = self._reach(s)[1][c1]
        self._avail = [None, None]
        new_mode = mode.copy()
        new_mode[c1 | c3 | c4] = TO_BAY
        new_mode[c2 | c5] = TO_ROAD
        self.mode[:, s] = new_mode
        np.copyto(self.deferred[:, s], hold, where=mask)
        man_s = self.man[:, s]                      # (ok and unav are disjoint)
        np.copyto(man_s, man, where=ok)
        np.copyto(man_s, STAY, where=unav)
        executed = np.where(unav, STAY, man)
        return executed, unav

    # --- per frame --------------------------------------------------------------------------------
    # Both cars at once: the per-car state is stored car-major (``self.x.T`` is (2, N), one contiguous row per
    # car), so a frame's controller and kinematics run as one call over (cars, N) with the per-car constants
    # (direction, lane heading, stop points) broadcast - the arithmetic of the car-by-car code, element for
    # element, so the results are the same bits.  What the single env does car after car and the other car
    # reads (the ego's mode and speed clip before the oncoming car's envelope) keeps that order.
    @staticmethod
    def _sides(S) -> tuple[np.ndarray, slice]:
        """(the car indices of the row slice S - both cars or one - and the slice of each row's other car)."""
        sides = np.arange(2)[S]
        if len(sides) == 2:
            return sides, slice(None, None, -1)
        return sides, slice(1 - int(sides[0]), 2 - int(sides[0]))

    @staticmethod
    def _rows(need: np.ndarray, S) -> tuple[slice, slice] | None:
        """(rows of ``need`` (one per car of S) that have any True, as a row slice and the cars' slice), or
        None: a block of the controller runs only for the cars that need it (elementwise, so the same bits)."""
        k = need.shape[0]
        hit = [r for r in range(k) if _any(need[r])]
        if not hit:
            return None
        if len(hit) == k:
            return slice(0, k), S
        s = int(np.arange(2)[S][hit[0]])
        return slice(hit[0], hit[0] + 1), slice(s, s + 1)

    def _bay_stop_at(self, car: np.ndarray, env: np.ndarray, kk: np.ndarray) -> np.ndarray:
        """bay_stop() for the cars ``car`` of envs ``env`` at their bays ``kk`` (>= 0), elementwise."""
        o = 1 - car
        L = self.L
        fwd = self._dir2[car, 0] > 0
        stop = self.stop_p[car, kk]
        x_me, xo = self.x[env, car], self.x[env, o]
        p_me = np.where(fwd, x_me, L - x_me)
        po = np.where(fwd, xo, L - xo)
        p0, p1 = self.bays_p[car, kk, 0], self.bays_p[car, kk, 1]
        cand = (self.envelope[env, car] & ~self.arrived[env, o] & (self.y[env, o] > self.half_off) & (po > p_me)
                & (p0 - LENGTH <= po) & (po <= p1 + LENGTH))
        alt = po - (LENGTH + LENGTH) / 2 - self.p.margin - self.p.exit_margin
        return np.where(cand, np.minimum(stop, alt), stop)

    def _path_gap2(self, S, O, mode: np.ndarray | None, v_other: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Controller.path_gap (the gap to the other car on my path, its speed along it) for the cars of S at
        once, with the other car's speed as each car's command saw it (``mode`` None: all in the road mode):
        (gap, speed, on my path) - the gap and speed are path_gap's where on my path (elsewhere it gives
        inf and 0)."""
        X, Y = self.x.T, self.y.T
        d = self._dir2[S]
        y_ref = 0.0 if mode is None else np.where((mode == TO_BAY) | (mode == BAY), self.cfg.bay_offset, 0.0)
        dx = d * (X[O] - X[S])
        half = (LENGTH + LENGTH) / 2
        w = (WIDTH + WIDTH) / 2 + self.p.lat_margin
        yo = Y[O]
        vyo = v_other * self.sin_h.T[O]
        vxo = v_other * self.cos_h.T[O]
        ok = (~self.arrived.T[O] & ~(dx <= -half + 0.5)
              & ~(np.minimum(np.abs(yo - y_ref), np.abs(yo + 0.5 * vyo - y_ref)) >= w))
        # (gap, speed) where ok - elsewhere the gap is inf and the speed 0, which the caller never reads
        return dx - half, d * vxo, ok

    def _command(self, on: np.ndarray) -> None:
        """Controller.command for every car on the road (``on``: (2, N)): sets acc / steer (and modes).

        The road mode's formulas run over all cars; what only a car off the road mode needs (its lateral
        mode's end, the deferred moves, the speed target of a bay, the bay's stop point, the bay lane's
        centre line) runs for those few cars, picked by flat index - elementwise, so the same bits."""
        p, cfg = self.p, self.cfg
        ACC, STEER = self.acc.T, self.steer.T
        if self.action_kind == "continuous":        # the ego's command is its action
            m0 = on[AGENT]
            np.copyto(ACC[AGENT], self.raw[:, 0], where=m0)
            np.copyto(STEER[AGENT], self.raw[:, 1], where=m0)
            S = slice(1, 2)
        else:
            S = slice(0, 2)
        M = on[S]
        if not _any(M):
            return
        sides, O = self._sides(S)
        N = self.n
        Y, V, MODE = self.y.T, self.v.T, self.mode.T
        y = Y[S]
        mode = MODE[S].copy()
        flat = lambda a: a.reshape(-1)                 # noqa: E731  (the (cars, N) rows, C-contiguous)
        # the cars of S on the road that are not in the road mode, by flat index into (cars, N)
        off_road = M & (mode != ROAD)
        nr = _nz(off_road) if _any(off_road) else None
        if nr is not None:                          # a lateral move's end
            md, yr = flat(mode)[nr], flat(y)[nr]
            to_bay_done = (md == TO_BAY) & (np.abs(yr - cfg.bay_offset) < p.lateral_tol)
            to_road_done = ~to_bay_done & (md == TO_ROAD) & (np.abs(yr) < p.lateral_tol)
            md[to_bay_done] = BAY
            md[to_road_done] = ROAD
            flat(mode)[nr] = md
            flat(self.bay.T[S])[nr[to_road_done]] = -1
        env = M & self.envelope.T[S]
        env_any = _any(env)
        man = self.man.T[S]
        v_other = V[O].copy() if len(sides) == 2 else V[O]     # the other car's speed as each command saw it
        # car after car: the envelope's deferred moves (reading the other car's mode and speed as the
        # single env leaves them; only a car off the road mode has one), this car's mode, its reversing clip
        for r, s in enumerate(sides.tolist()):
            if env_any and nr is not None and _any(off_road[r]) and _any(env[r]):
                e, mr = env[r], mode[r]
                dfr = self.deferred.T[s]
                held = dfr & ((mr == BAY) | (mr == TO_BAY))
                a = e & held
                if _any(a):
                    self._and_clear(a, s)
                b = e & ~held & (mr == TO_ROAD) & (y[r] > self.half_off) & ((man[r] == UP) | (man[r] == ADVANCE))
                if _any(b):
                    self._and_clear(b, s, 0.5, negate=True)
                np.copyto(mr, TO_ROAD, where=a)
                np.copyto(dfr, False, where=a)
                np.copyto(mr, TO_BAY, where=b)
                np.copyto(dfr, True, where=b)
            if nr is not None:
                MODE[s] = mode[r]
            neg = M[r] & (V[s] < 0)
            if _any(neg):
                np.copyto(V[s], 0.0, where=neg)
        if len(sides) == 2:
            v_other[1] = V[AGENT]                  # the oncoming car's command ran after the ego's clip
        speed = V[S]
        cruise = self.cruise.T[S]
        go = (man == ADVANCE) | (man == UP)
        v_t = np.where(go, cruise, 0.0)            # the road mode's speed target
        stop_now = None
        lat_nr = None
        if nr is not None:                          # the lateral modes' speed targets and the bay's stop point
            md, mn, cr = flat(mode)[nr], flat(man)[nr], flat(cruise)[nr]
            vb = np.minimum(cr, p.v_bay)
            go_r = flat(go)[nr]
            to_bay_r, in_bay_r = md == TO_BAY, md == BAY
            vt = np.where(md == ROAD, np.where(go_r, cr, 0.0),
                          np.where(to_bay_r, np.where(mn != STAY, vb, vb * 0.5),
                                   np.where(in_bay_r, 0.0, np.where(go_r, vb, p.v_creep))))
            bay_r = flat(self.bay.T[S])[nr]
            lr = (md != ROAD) & (bay_r >= 0)
            if self.K and _any(lr):
                car = sides[nr // N]
                env_i = nr % N
                kk = np.maximum(bay_r, 0)
                stop = self.stop_p[car, kk]             # a bay's stop point: computed for the cars at it only
                at = _nz(to_bay_r | in_bay_r)
                if len(at):
                    stop[at] = self._bay_stop_at(car[at], env_i[at], kk[at])
                x_me = self.x[env_i, car]
                dd = stop - np.where(self._dir2[car, 0] > 0, x_me, self.L - x_me)
                to_road = md == TO_ROAD
                ext = to_road | (to_bay_r & (dd < 0))
                dd = np.where(ext, dd + p.exit_margin, dd)
                vt = np.where(lr & ext & to_bay_r, np.minimum(vt, p.v_creep), vt)
                dd = np.where(to_road & (flat(y)[nr] < self.half_off), np.inf, dd)
                vt = np.where(lr, np.minimum(vt, np.sqrt(2 * p.b_comf * np.maximum(dd, 0.0))), vt)
                stop_now = np.zeros(M.shape, bool)
                flat(stop_now)[nr] = lr & (dd < 0)
            flat(v_t)[nr] = vt
            lat_nr = (to_bay_r | in_bay_r)
        brk = None
        if env_any:                                # the envelope's speed on the path to the other car
            ec = env
            if nr is not None:
                in_bay = np.zeros(M.shape, bool)
                flat(in_bay)[nr] = flat(mode)[nr] == BAY
                ec = env & ~in_bay
            rows = self._rows(ec, S)
            if rows is not None:
                R, SR = rows
                ec = ec[R]
                mode_R = mode[R] if nr is not None else None
                gap, vo, on_path = self._path_gap2(SR, self._sides(SR)[1], mode_R, v_other[R])
                fin = ec & on_path & np.isfinite(gap)
                v_env = self.envelope_speed(gap, vo)        # read only where fin
                vt = v_t[R]
                b = fin & (v_env < vt)
                if nr is not None:
                    v_new = np.where(mode_R == TO_BAY, np.where(gap > p.margin / 2, np.maximum(v_env, p.v_creep), 0.0),
                                     v_env)
                else:
                    v_new = v_env
                np.copyto(vt, v_new, where=b)
                brk = np.zeros(M.shape, bool)
                brk[R] = b
                stop_b = b & (gap < p.margin)
                if _any(stop_b):
                    if stop_now is None:
                        stop_now = np.zeros(M.shape, bool)
                    stop_now[R] |= stop_b
        np.copyto(self.braking.T[S], False if brk is None else brk, where=M)
        acc = _clip((v_t - speed) / p.tau_acc, -p.b_max, p.a_max)
        if stop_now is not None and _any(stop_now):
            acc = np.where(stop_now, np.where(speed > 0, -p.b_max, 0.0), acc)
        np.copyto(acc, 0.0, where=(speed <= 0) & (acc < 0))
        # highway-env's steering_control towards the target lane (road or bay lane of my direction); a car
        # on its lane's centre line with the lane's heading steers 0 (the formulas give a zero there), so
        # the formulas run for the others only
        h, h_lane, sgn = self.h.T[S], self._h_lane2[S], self._dir2[S]
        if lat_nr is not None and _any(lat_nr):
            y0 = np.zeros(M.shape)
            flat(y0)[nr[lat_nr]] = cfg.bay_offset
            on_line = y == y0
        else:
            y0 = None
            on_line = y == 0.0
        steering = M & (speed > 0.05) & ~(on_line & (h == h_lane))
        steer = np.zeros(M.shape)
        if _any(steering):
            i = _nz(steering)
            sgn_i = np.take(self._sgn_flat[S].reshape(-1), i)
            lane_i = np.take(self._lane_flat[S].reshape(-1), i)
            y_i = flat(y)[i] if y0 is None else flat(y)[i] - flat(y0)[i]
            flat(steer)[i] = _steering(sgn_i * y_i, flat(speed)[i], flat(h)[i], lane_i)
        np.copyto(ACC[S], acc, where=M)
        np.copyto(STEER[S], steer, where=M)

    def _kinematics(self, on: np.ndarray) -> None:
        """highway-env Vehicle.step (clip_actions, bicycle model, impact) for every car in ``on`` (2, N)."""
        dt = self.dt
        X, Y, H, V, ACC = self.x.T, self.y.T, self.h.T, self.v.T, self.acc.T
        if V.max() > MAX_SPEED or V.min() < MIN_SPEED:
            acc = np.where(V > MAX_SPEED, np.minimum(ACC, 1.0 * (MAX_SPEED - V)),
                           np.where(V < MIN_SPEED, np.maximum(ACC, 1.0 * (MIN_SPEED - V)), ACC))
            np.copyto(ACC, acc, where=on)
        else:
            acc = ACC
        # the slip angle: 0 for a car that does not steer (arctan(tan(0) / 2) is that 0), so its heading
        # H + beta is H (cos / sin from the cache) and its heading does not change (V * sin(0) adds a zero);
        # the formulas run for the cars that steer only (elementwise: the same bits as on all)
        steer = self.steer.T
        turning = on & (steer != 0)
        cos_hb, sin_hb = self.cos_h.T, self.sin_h.T
        i = _nz(turning) if _any(turning) else None
        if i is not None:
            flat = lambda a: a.reshape(-1)             # noqa: E731  ((2, N) views of car-major storage)
            beta_i = np.arctan(1 / 2 * np.tan(flat(steer)[i]))
            hb_i = flat(H)[i] + beta_i
            cos_hb, sin_hb = cos_hb.copy(), sin_hb.copy()
            flat(cos_hb)[i] = np.cos(hb_i)
            flat(sin_hb)[i] = np.sin(hb_i)
        nx = X + V * cos_hb * dt
        ny = Y + V * sin_hb * dt
        HI = self.has_impact.T
        imp = on & HI
        if _any(imp):
            IMP = self.impact.transpose(1, 2, 0)            # (car, xy, N)
            nx = np.where(imp, nx + IMP[:, 0], nx)
            ny = np.where(imp, ny + IMP[:, 1], ny)
            np.copyto(self.crashed_car.T, True, where=imp)
            np.copyto(HI, False, where=imp)
        if i is not None:
            h_i = flat(H)[i]
            nh_i = h_i + flat(V)[i] * np.sin(beta_i) / (LENGTH / 2) * dt
            flat(H)[i] = nh_i
            flat(self.cos_h.T)[i] = np.cos(nh_i)
            flat(self.sin_h.T)[i] = np.sin(nh_i)
        np.copyto(V, V + acc * dt, where=on)
        np.copyto(X, nx, where=on)
        np.copyto(Y, ny, where=on)

    _PX = np.array([-LENGTH / 2, -LENGTH / 2, LENGTH / 2, LENGTH / 2])
    _PY = np.array([-WIDTH / 2, WIDTH / 2, WIDTH / 2, -WIDTH / 2])

    def _polygons(self, idx: np.ndarray) -> np.ndarray:
        """(M, 8, 2): both cars' corners in envs idx (the ego's four, then the oncoming car's)."""
        c, sn = self.cos_h[idx][:, :, None], self.sin_h[idx][:, :, None]          # (M, car, 1)
        X = c * self._PX + (-sn) * self._PY + self.x[idx][:, :, None]
        Y = sn * self._PX + c * self._PY + self.y[idx][:, :, None]
        return np.stack([X, Y], axis=-1).reshape(len(idx), 8, 2)

    _NEXT_CORNER = np.array([1, 2, 3, 0, 5, 6, 7, 4])

    def _collisions(self, m: np.ndarray) -> None:
        """highway-env's handle_collisions(ego, human, dt) on envs m (both cars on the road)."""
        dt = self.dt
        dx = self.x[:, HUMAN] - self.x[:, AGENT]
        dy = self.y[:, HUMAN] - self.y[:, AGENT]
        near = m & ~(np.sqrt(dx * dx + dy * dy) > (DIAGONAL + DIAGONAL) / 2 + self.v[:, AGENT] * dt)
        idx = _nz(near)
        if len(idx) == 0:
            return
        P = self._polygons(idx)                                           # (M, 8, 2): both polygons' corners
        A, B = P[:, :4], P[:, 4:]
        v = self.v[idx]
        vel = np.stack([v * self.cos_h[idx], v * self.sin_h[idx]], -1) * dt    # (M, car, xy)
        va, vb = vel[:, AGENT], vel[:, HUMAN]
        p1, p2 = P, P[:, self._NEXT_CORNER]                               # each edge's two ends
        Nn = np.stack([-p2[..., 1] + p1[..., 1], p2[..., 0] - p1[..., 0]], -1)
        Nn = Nn / np.sqrt((Nn * Nn).sum(-1))[..., None]                   # (M, 8, 2): the edges' normals
        pa = A[:, None, :, 0] * Nn[:, :, None, 0] + A[:, None, :, 1] * Nn[:, :, None, 1]   # (M, 8, 4)
        pb = B[:, None, :, 0] * Nn[:, :, None, 0] + B[:, None, :, 1] * Nn[:, :, None, 1]
        min_a, max_a, min_b, max_b = _min4(pa), _max4(pa), _min4(pb), _max4(pb)

        def interval(a0, a1, b0, b1):
            return np.where(a0 < b0, b0 - a1, a0 - b1)
        intersecting = ~(interval(min_a, max_a, min_b, max_b) > 0).any(1)
        rel = va - vb
        vp = Nn[..., 0] * rel[:, None, 0] + Nn[..., 1] * rel[:, None, 1]
        min_a2 = np.where(vp < 0, min_a + vp, min_a)
        max_a2 = np.where(vp < 0, max_a, max_a + vp)
        dist = interval(min_a2, max_a2, min_b, max_b)
        will = ~(dist > 0).any(1)
        if _any(will):
            j = np.argmin(np.abs(dist), axis=1)
            r = np.arange(len(idx))
            md = np.abs(dist[r, j])
            nsel = Nn[r, j]
            cd = A.mean(1) - B.mean(1)
            sign = np.where((cd * nsel).sum(-1) > 0, 1.0, -1.0)
            tr = md[:, None] * (nsel * sign[:, None])
            wi = idx[will]
            self.impact[wi, AGENT] = tr[will] / 2
            self.impact[wi, HUMAN] = -tr[will] / 2
            self.has_impact[wi] = True
        hit = idx[intersecting]
        self.crashed_car[hit] = True

    def _frames(self, run: np.ndarray) -> None:
        cfg, dt = self.cfg, self.dt
        step_r, arrive_r, crash_r = self.rewards
        cost = float(step_r) * dt / cfg.grid_step
        X, ARR, CRASHED, SCORES = self.x.T, self.arrived.T, self.crashed_car.T, self.scores.T
        goal = self._goal2
        fa = run.copy()
        self._avail = [None, None]
        for _ in range(self.frames):
            if not _any(fa):
                break
            on = fa & ~ARR                                   # (2, N): the cars on the road
            self._command(on)
            self._kinematics(on)
            both = on[AGENT] & on[HUMAN]
            if _any(both):
                self._collisions(both)
            np.copyto(self.time, self.time + dt, where=fa)      # (a masked ufunc is slower than a masked copy)
            np.copyto(SCORES, SCORES + cost, where=on)
            reached = np.empty((2, self.n), bool)
            np.less_equal(X[AGENT], goal[AGENT], out=reached[AGENT])
            np.greater_equal(X[HUMAN], goal[HUMAN], out=reached[HUMAN])
            arr = on & reached & ~CRASHED
            if _any(arr):
                np.copyto(ARR, True, where=arr)
                np.copyto(self.arrival_time.T, self.time, where=arr)
                np.add(SCORES, arrive_r, out=SCORES, where=arr)
                for s in (AGENT, HUMAN):
                    self.first[arr[s] & (self.first == 0)] = s + 1
            both = fa & ~ARR[AGENT] & ~ARR[HUMAN]
            if _any(both):
                # the clearance is at least its x part, so only envs whose x part is below their minimum
                # gap can lower it (the others' minimum(min_gap, clearance) is min_gap)
                both &= np.abs(X[AGENT] - X[HUMAN]) - LENGTH < self.min_gap
                k = np.count_nonzero(both)
                if k > self.n // 4:
                    self.min_gap = np.where(both, np.minimum(self.min_gap, self.clearance()), self.min_gap)
                elif k:
                    r = _nz(both)
                    self.min_gap[r] = np.minimum(self.min_gap[r], self.clearance(r))
            crash = fa & (CRASHED[AGENT] | CRASHED[HUMAN])
            if _any(crash):
                self.crashed[crash] = True
                np.add(SCORES, crash_r, out=SCORES, where=crash & ~ARR)
            fa &= ~crash & ~(ARR[AGENT] & ARR[HUMAN])

    def clearance(self, idx: np.ndarray | None = None) -> np.ndarray:
        """The gap between the two cars' boxes (0 when they overlap), of all envs or of envs idx."""
        x, y = (self.x, self.y) if idx is None else (self.x[idx], self.y[idx])
        dx = np.abs(x[:, 0] - x[:, 1]) - LENGTH
        dy = np.abs(y[:, 0] - y[:, 1]) - WIDTH
        return np.where((dx <= 0) & (dy <= 0), 0.0, np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0)))

    # --- abstraction ------------------------------------------------------------------------------
    def cells_at(self, x, y) -> np.ndarray:
        cfg, n = self.cfg, self.grid.n
        col = _clip(np.floor(x / cfg.segment), 0, n - 1).astype(np.int64)
        out = col.copy()
        pulled = y > self.half_off
        if _any(pulled) and self.K:
            best = np.full(x.shape, -1, np.int64)
            dist = np.full(x.shape, np.inf)
            for k, (b0, ln) in enumerate(cfg.bays):
                dk = np.maximum(np.maximum(b0 - x, 0.0), x - b0 - ln)
                better = dk < dist
                best = np.where(better, k, best)
                dist = np.where(better, dk, dist)
            best = np.where(dist <= 5.0, best, -1)
            for k in range(self.K):
                bc = self.bay_cols[k]
                sel = pulled & (best == k)
                if _any(sel) and len(bc):
                    c = bc[np.argmin(np.abs(bc[None, :] - col[sel][:, None]), axis=1)]
                    out[sel] = n + c
        return out

    def _cars(self, idx: np.ndarray | None = None) -> tuple:
        """(x, y, v, cos h, arrived) of the envs idx (all: the arrays themselves), (M, 2) each."""
        if idx is None:
            return self.x, self.y, self.v, self.cos_h, self.arrived
        return self.x[idx], self.y[idx], self.v[idx], self.cos_h[idx], self.arrived[idx]

    def now_cells(self, st: tuple | None = None) -> np.ndarray:
        """(N, 2) cells of both cars now (the goal cell once arrived); ``st``: :meth:`_cars` of some envs."""
        X, Y, _, _, ARR = st or self._cars()
        c = self.cells_at(X, Y)
        goal = np.array(self.grid.goal)
        return np.where(ARR, goal[None, :], c)

    def view_cells(self, now: np.ndarray, st: tuple | None = None) -> np.ndarray:
        """predicted_cells: each car's cell as the other's pilot sees it (``now``: :meth:`now_cells` of
        ``st``)."""
        X, Y, V, COS, ARR = st or self._cars()
        cfg, n = self.cfg, self.grid.n
        if cfg.lookahead != 0 or cfg.view == "gap":
            return self._view_cells(now, (X, Y, V, COS, ARR))
        # no lookahead: a car's predicted position is its own (clipped to the road: X + vx * 0 is X), so
        # where it is on the road its cell is its cell now, and the "short" case (a cell past the other
        # car's, seen from behind it) cannot arise; only the level case remains - the general formulas'
        # values, in fewer steps (envs with a car off the road's ends take the general path)
        L = float(cfg.road_length)
        inside = (X >= 0.0) & (X <= L)
        out = now.copy()
        half = (LENGTH + LENGTH) / 2
        if cfg.view == "level":
            for i in (AGENT, HUMAN):
                j = 1 - i
                ni, nj = now[:, i], now[:, j]
                lvl = ~ARR[:, i] & (ni < n) & ~ARR[:, j] & (ni % n == nj % n)
                if _any(lvl):
                    r = _nz(lvl)
                    d = 1 if i == HUMAN else -1
                    cj = nj[r] % n
                    dxl = d * (X[r, j] - X[r, i])
                    out[r, i] = np.where(np.abs(dxl) >= half, _clip(np.where(dxl > 0, cj - d, cj + d), 0, n - 1),
                                         ni[r])
        if not inside.all():
            r = _nz(~inside.all(axis=1))
            out[r] = self._view_cells(now[r], tuple(a[r] for a in (X, Y, V, COS, ARR)))
        return out

    def _view_cells(self, now: np.ndarray, st: tuple) -> np.ndarray:
        """view_cells' general formulas (any lookahead and view)."""
        X, Y, V, COS, ARR = st
        cfg, n = self.cfg, self.grid.n
        h = float(cfg.lookahead)
        view = cfg.view
        out = now.copy()
        half = (LENGTH + LENGTH) / 2
        for i in (AGENT, HUMAN):
            j = 1 - i
            skip = ARR[:, i] | (now[:, i] >= n)
            vx = V[:, i] * COS[:, i]
            x = _clip(X[:, i] + vx * h, 0.0, cfg.road_length)
            cj = now[:, j] % n
            oa = ARR[:, j]
            if view == "gap":
                dj = 1 if j == HUMAN else -1
                dx = dj * (x - X[:, j])
                k = np.maximum(1, np.ceil((np.abs(dx) - half) / cfg.segment)).astype(np.int64)
                c = np.where(np.abs(dx) < half, cj, np.where(dx > 0, cj + dj * k, cj - dj * k))
                c = _clip(c, 0, n - 1)
                c = np.where(oa, self.cells_at(x, Y[:, i]), c)
            else:
                c = self.cells_at(x, Y[:, i])
                ci = now[:, i] % n
                d = 1 if i == HUMAN else -1
                lvl = (view == "level") & ~oa & (c % n == cj)
                dxl = d * (X[:, j] - x)
                c_l = np.where(np.abs(dxl) >= half, _clip(np.where(dxl > 0, cj - d, cj + d), 0, n - 1), c)
                short = ~lvl & ~oa & (now[:, j] < n) & (d * (cj - ci) > 0) & (d * (c - cj) >= 0)
                c = np.where(lvl, c_l, np.where(short, cj - d, c))
            out[:, i] = np.where(skip, now[:, i], c)
        return out

    def own_cells(self, now: np.ndarray, st: tuple | None = None) -> np.ndarray:
        """stop_cells: each car's cell at its stopping point (ScenarioConfig.stop_cell)."""
        X, Y, V, COS, ARR = st or self._cars()
        cfg, n = self.cfg, self.grid.n
        decel = self.p.b_comf
        out = now.copy()
        for i in (AGENT, HUMAN):
            j = 1 - i
            vx = V[:, i] * COS[:, i]
            skip = ARR[:, i] | (np.abs(vx) < 1e-3) | (now[:, i] >= n)
            x = _clip(X[:, i] + np.sign(vx) * vx * vx / (2 * decel), 0.0, cfg.road_length)
            c = self.cells_at(x, np.zeros(len(X)))
            d = 1 if i == HUMAN else -1
            ci, cj = now[:, i] % n, now[:, j] % n
            short = ~ARR[:, j] & (now[:, j] < n) & (d * (cj - ci) > 0) & (d * (c - cj) >= 0)
            c = np.where(short, cj - d, c)
            out[:, i] = np.where(skip, now[:, i], c)
        return out

    def _ab_update(self, idx: np.ndarray) -> None:
        """Push the cells of envs idx onto their history rings (computed for those envs only; a ring that
        is never read - the predicted cells without a view, the own cells without stop_cell - is not
        written)."""
        st = None if len(idx) == self.n else self._cars(idx)
        now = self.now_cells(st)
        pred = self.view_cells(now, st) if self.look else None
        own = self.own_cells(now, st) if self.cfg.stop_cell else None
        self._ab_version += 1
        slot = self._ring_base[idx] + self.count[idx] % (self.lag + 1)
        for ring, cells in ((self.hist, now), (self.hist_pred, pred), (self.hist_own, own)):
            if cells is None:
                continue
            if st is None:                  # computed for all envs, in env order
                cells = cells[idx]
            _pairs(ring)[slot] = _pairs(np.ascontiguousarray(cells))
        self.count[idx] += 1
        self.ab_time[idx] = self.time[idx]

    def _state(self, hist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(cells now (N, 2), previous cells (N, 2), NONE before one grid step) - read-only arrays, kept
        until the next :meth:`_ab_update` (the pilots, the key, the observation all read them)."""
        key = id(hist)
        hit = self._state_cache.get(key)
        if hit is not None and hit[0] == self._ab_version:
            return hit[1], hit[2]
        L = self.lag + 1
        ring = _pairs(hist)
        cur = np.take(ring, self._ring_base + (self.count - 1) % L).view(np.int64).reshape(self.n, 2)
        prev = np.take(ring, self._ring_base + self.count % L).view(np.int64).reshape(self.n, 2)
        young = self.count <= self.lag
        if _any(young):
            prev[young] = NONE
        cur.flags.writeable = False
        prev.flags.writeable = False
        self._state_cache[key] = (self._ab_version, cur, prev)
        return cur, prev

    def cur_cells(self) -> np.ndarray:
        return self._state(self.hist)[0]

    def grid_t(self) -> np.ndarray:
        return (self.ab_time // self.cfg.grid_step + 1e-9).astype(np.int64)

    def pilot_key(self, s: int) -> np.ndarray:
        """(13, N) int64: what the single env's pilot keys a decision on (cells now and before, the
        predicted and own cells now and before - zeros where unused - and side s's mode), one row per
        component (so comparing keys reduces over rows, not along each env's short row)."""
        key = np.zeros((13, self.n), np.int64)
        rows = [(0, self.hist)]
        if self.look:
            rows.append((4, self.hist_pred))
        if self.cfg.stop_cell:
            rows.append((8, self.hist_own))
        for r0, ring in rows:
            cur, prev = self._state(ring)
            key[r0:r0 + 2] = cur.T
            key[r0 + 2:r0 + 4] = prev.T
        key[12] = self.mode[:, s]
        return key

    def grid_obs(self, side: int, idx: np.ndarray):
        """(me, other, me_prev, other_prev, t) of the grid observation of ``side`` in envs idx (the
        Abstraction.observation the single env's pilot builds)."""
        own_c, own_p = self._state(self.hist_own if self.cfg.stop_cell else self.hist)
        oth_c, oth_p = self._state(self.hist_pred if self.look else self.hist)
        o = 1 - side
        t = self.grid_t()
        return (own_c[idx, side], oth_c[idx, o], own_p[idx, side], oth_p[idx, o], t[idx])

    # --- the scripted drivers ---------------------------------------------------------------------
    def _perceive(self, m: np.ndarray) -> dict:
        s, o, d = HUMAN, AGENT, 1.0
        present = ~self.arrived[:, o]
        my_speed = self.v[:, s].copy()
        my_p = self.progress(s, self.x[:, s])
        dx = d * (self.x[:, o] - self.x[:, s])
        gap = dx - LENGTH
        vme = d * (self.v[:, s] * self.cos_h[:, s])
        vo = d * (self.v[:, o] * self.cos_h[:, o])
        closing = vme - vo
        in_path = np.abs(self.y[:, o] - self.y[:, s]) < WIDTH + 0.5
        ok = in_path & (closing > 0.05) & (dx > 0)
        ttc = np.where(ok, gap / np.where(ok, closing, 1.0), np.inf)
        ttc = np.maximum(ttc, 0.0)
        per = {
            "present": present, "gap": np.where(present, gap, np.inf), "ahead": np.where(present, dx, np.inf),
            "closing": np.where(present, closing, 0.0), "ttc": np.where(present, ttc, np.inf),
            "in_path": present & in_path, "passed": np.where(present, dx < -LENGTH, True),
            "pulled": present & (self.y[:, o] > self.half_off),
            "other_speed": np.where(present, self.v[:, o], 0.0),
            "other_acc": np.where(present, self.acc[:, o], 0.0),
            "other_lateral": np.where(present, self.v[:, o] * self.sin_h[:, o], 0.0),
            "my_speed": my_speed, "my_p": my_p}
        # noise (the single env draws two normals per perception while the other is present)
        noise = self.dv["noise"]
        nz = m & (noise > 0) & present
        if _any(nz):
            r = _nz(nz)
            at = r * self.zs.shape[1] + self.zi[r]          # flat positions in the noise blocks
            z1 = np.take(self.zs.reshape(-1), at)
            z2 = np.take(self.zs.reshape(-1), at + 1)
            self.zi[r] += 2
            g = per["gap"].copy()
            c = per["closing"].copy()
            g[r] = g[r] * np.exp(noise[r] * z1)
            c[r] = c[r] + (2 * noise[r]) * z2
            per["gap"], per["closing"] = g, c
            t_ok = nz & per["in_path"] & (c > 0.05) & (per["ahead"] > 0)
            per["ttc"] = np.where(t_ok, np.maximum(g, 0.0) / np.where(t_ok, c, 1.0), per["ttc"])
        return per

    _MEM = ("present", "gap", "ahead", "closing", "ttc", "in_path", "passed", "pulled", "other_speed",
            "other_acc", "other_lateral", "my_speed", "my_p")

    def _perceived(self, m: np.ndarray) -> dict:
        per = self._perceive(m)
        Lm = self.mem_len
        r = _nz(m)
        vec = np.stack([np.asarray(per[k], float) for k in self._MEM], axis=1)
        rows = self.mem.reshape(-1, len(self._MEM))        # (N * Lm, 13): each env's ring, flat
        rows[r * Lm + self.mem_count[r] % Lm] = vec[r]
        self.mem_count[r] += 1
        k = self.mem_count
        old_i = np.maximum(0, k - 1 - self.delay)
        old = np.take(rows, np.arange(self.n) * Lm + old_i % Lm, axis=0)
        same = (old_i == k - 1)
        o = {name: old[:, j] for j, name in enumerate(self._MEM)}
        use_old = m & ~same & (o["present"] > 0.5)
        if not _any(use_old):
            return per
        moved = per["my_p"] - o["my_p"]
        gap = o["gap"] - moved
        ahead = o["ahead"] - moved
        closing = o["closing"] + (per["my_speed"] - o["my_speed"])
        oip = o["in_path"] > 0.5
        t_ok = oip & (closing > 0.05) & (ahead > 0)
        ttc = np.where(t_ok, np.maximum(gap, 0.0) / np.where(t_ok, closing, 1.0), np.inf)
        new = {"present": np.ones(self.n, bool), "gap": gap, "ahead": ahead, "closing": closing, "ttc": ttc,
               "in_path": oip, "passed": ahead < -LENGTH, "pulled": o["pulled"] > 0.5,
               "other_speed": o["other_speed"], "other_acc": o["other_acc"], "other_lateral": o["other_lateral"],
               "my_speed": per["my_speed"], "my_p": per["my_p"]}
        return {k: np.where(use_old, new[k], per[k]) for k in per}

    def _push(self, per: dict) -> np.ndarray:
        dv, mode = self.dv, self.mode[:, HUMAN]
        v = np.maximum(per["my_speed"], 3.0)
        stop_dist = dv["s0"] + v * (dv["reaction"] + self.step_seconds) + v * v / (2 * 4.0)
        a = np.where((per["ttc"] < dv["ttc_brake"]) | (per["gap"] < stop_dist), STAY, ADVANCE)
        a = np.where((per["my_speed"] < 0.3) & (per["other_speed"] < 0.3) & (per["gap"] < 15.0), STAY, a)
        a = np.where(per["passed"] | ~per["in_path"], ADVANCE, a)
        return np.where((mode == BAY) | (mode == TO_BAY), UP, a)

    def _bay_between(self, per: dict) -> tuple[np.ndarray, np.ndarray]:
        best, best_d = np.full(self.n, -1, np.int64), np.full(self.n, np.inf)
        for k in range(self.K):
            p0 = self.bays_p[HUMAN, k, 0]
            d_entry = p0 - per["my_p"]
            ok = ~(self.stop_p[HUMAN, k] - per["my_p"] < 4.0) & ~(per["present"] & (p0 > per["my_p"] + per["ahead"]))
            better = ok & (d_entry < best_d)
            best = np.where(better, k, best)
            best_d = np.where(better, d_entry, best_d)
        return best, best_d

    def _yield(self, per: dict, m: np.ndarray) -> np.ndarray:
        """Driver._yield (updates the patience clock where it applies to envs ``m``)."""
        dv, mode = self.dv, self.mode[:, HUMAN]
        in_bay = (mode == BAY) | (mode == TO_BAY)
        # in a bay
        waiting = per["pulled"] & (per["other_speed"] < 0.3)
        upd = m & in_bay & ~per["passed"]
        self.wait = np.where(upd, np.where(waiting, self.wait + self.step_seconds, 0.0), self.wait)
        a_bay = np.where(per["passed"] | (upd & waiting & (self.wait > dv["patience"])), UP,
                         np.where(mode == TO_BAY, DOWN, STAY))
        # leaving a bay
        a_out = np.where(per["passed"] | per["pulled"] | (per["gap"] > 25), UP, DOWN)
        # on the road
        near = (per["gap"] < dv["yield_dist"]) | (per["ttc"] < dv["ttc_yield"])
        reach = self.down_reachable(HUMAN) >= 0
        k, d_entry = self._bay_between(per)
        v = per["my_speed"]
        approach = np.where((d_entry < v * v / (2 * 3.0) + 2.0) & (v > 5.0), STAY,
                            np.where(per["gap"] > 2 * d_entry + 8, ADVANCE, STAY))
        a_road = np.where(k >= 0, np.where(d_entry > -2.0, approach, STAY),
                          np.where(per["gap"] < dv["yield_dist"], STAY, ADVANCE))
        a_road = np.where(reach, DOWN, a_road)
        a_road = np.where(near, a_road, ADVANCE)
        a_road = np.where(per["passed"] | per["pulled"], ADVANCE, a_road)
        return np.where(in_bay, a_bay, np.where(mode == TO_ROAD, a_out, a_road))

    def _decide_scripted(self, m: np.ndarray) -> np.ndarray:
        per = self._perceived(m)
        kind = self.kind
        tom = m & (kind == KIND_TOM)
        push_mask = kind == KIND_PUSHER
        if _any(tom):
            lim = self.cfg.speed_limit
            look = tom & per["present"] & ~per["passed"]
            ev = np.zeros(self.n)
            ev += np.where(per["pulled"] | (per["other_lateral"] > 0.5), 2.0, 0.0)
            ev += np.where((per["other_acc"] < -1.0) | (per["other_speed"] < 0.4 * lim), 1.0, 0.0)
            ev -= np.where((per["other_speed"] > 0.8 * lim) & (per["other_acc"] >= -0.2) & (per["gap"] < 80), 1.0, 0.0)
            self.logit = np.where(look, _clip(self.logit + self.dv["rate"] * ev, -8, 8), self.logit)
            mode = self.mode[:, HUMAN]
            moving = (mode == BAY) | (mode == TO_BAY) | (mode == TO_ROAD)
            belief = 1 / (1 + np.exp(-self.logit))
            push_mask = push_mask | (tom & ~moving & (belief > self.dv["threshold"]))
        yield_m = m & ~push_mask
        a_push = self._push(per)
        a_yield = self._yield(per, yield_m) if _any(yield_m) else a_push
        return np.where(push_mask, a_push, a_yield)

    # --- step -------------------------------------------------------------------------------------
    def step(self, ego_action, mask: np.ndarray | None = None) -> np.ndarray:
        """One env step of the envs in ``mask`` (default: all not done); returns the ego's reward (N,)."""
        run = ~self.done if mask is None else (mask & ~self.done)
        if self.action_kind == "manoeuvre":
            a = np.asarray(ego_action, dtype=np.int64).reshape(self.n)
            ego_on = run & ~self.arrived[:, AGENT]
            ex, un = self.apply(AGENT, a, ego_on)
            self.exec_ego = np.where(run, np.where(ego_on, ex, 1), self.exec_ego)
            self.unav_ego = np.where(run, ego_on & un, self.unav_ego)
        else:
            u = _clip(np.asarray(ego_action, dtype=float).reshape(self.n, 2), -1, 1)
            acc = np.where(u[:, 0] >= 0, u[:, 0] * self.p.a_max, u[:, 0] * self.p.b_max)
            self.raw[run, 0] = acc[run]
            self.raw[run, 1] = (u[:, 1] * MAX_STEERING_ANGLE)[run]
        h_on = run & ~self.arrived[:, HUMAN]
        if _any(h_on):
            if self.grid_driver:
                m, _ = self.human_pilot.decide(h_on, self.rngs)
            else:
                m = self._decide_scripted(h_on)
            ex, _ = self.apply(HUMAN, m, h_on)
            self.exec_human = np.where(h_on, ex, self.exec_human)
        before = self.scores[:, AGENT].copy()
        self._frames(run)
        self.steps[run] += 1
        self._ab_update(_nz(run))
        term = run & (self.crashed | self.arrived.all(1))
        trunc = run & ~term & (self.time >= self.cfg.time_limit - 1e-9)
        self.outcome[term] = np.where(self.crashed[term], OUT_COLLISION, OUT_PASSED)
        self.outcome[trunc] = np.where(self.arrived[trunc].any(1), OUT_TIMEOUT, OUT_DEADLOCK)
        self.done |= term | trunc
        self.last_term, self.last_trunc = term, trunc
        return np.where(run, self.scores[:, AGENT] - before, 0.0)

    # --- observations -----------------------------------------------------------------------------
    def kinematics(self, out: np.ndarray | None = None) -> np.ndarray:
        """(N, 2, 7) float32: present, x, y, vx, vy scaled to [-1, 1], cos / sin heading (0 once arrived);
        written into ``out`` (an (N, 2, 7) float32 view) if given.  Each value is the float64 formula cast
        to float32 (the scaled ones clipped first: the same numbers as clipping after the cast)."""
        cfg = self.cfg
        vmax = 1.5 * cfg.speed_limit
        ylo, yhi = cfg.y_range
        c, sn = self.cos_h, self.sin_h
        k = np.empty((self.n, 2, 7), np.float32) if out is None else out
        k[..., 0] = 1.0
        k[..., 1] = _clip(2.0 * (self.x - 0.0) / (float(cfg.road_length) - 0.0) - 1.0, -1.0, 1.0)
        k[..., 2] = _clip(2.0 * (self.y - ylo) / (yhi - ylo) - 1.0, -1.0, 1.0)
        k[..., 3] = _clip(2.0 * (self.v * c - -vmax) / (vmax - -vmax) - 1.0, -1.0, 1.0)
        k[..., 4] = _clip(2.0 * (self.v * sn - -vmax) / (vmax - -vmax) - 1.0, -1.0, 1.0)
        k[..., 5], k[..., 6] = c, sn
        arr = self.arrived
        if _any(arr):
            k[arr] = 0.0
        return k

    def cell_slots(self) -> np.ndarray:
        cur, prev = self._state(self.hist)
        slots = np.concatenate([cur, prev], axis=1)
        return np.where(slots == NONE, 2 * self.grid.n, slots)

    def time_obs(self) -> np.ndarray:
        return np.minimum(self.time / self.cfg.time_limit, 1.0).astype(np.float32)

    def flat_obs(self) -> np.ndarray:
        n_slots = 2 * self.grid.n + 1
        N, K = self.n, 2 * 7
        D = K + 4 * n_slots + 1
        out = np.zeros((N, D), np.float32)
        self.kinematics(out[:, :K].reshape(N, 2, 7))      # a view: the row's first K values, split by car
        hot = self.cell_slots() + (np.arange(N) * D)[:, None] + (K + n_slots * np.arange(4))[None, :]
        out.reshape(-1)[hot.reshape(-1)] = 1.0
        out[:, -1] = self.time_obs()
        return out

    def dict_obs(self) -> dict:
        return {"kinematics": self.kinematics(), "cells": self.cell_slots(), "time": self.time_obs()[:, None]}

    def action_masks(self) -> np.ndarray:
        m = self.available(AGENT).copy()
        off = self.arrived[:, AGENT] | self.done
        m[off] = (False, True, False, False)
        return m


__all__ = ["BatchedScene", "BatchPilot", "PolicyRunner", "OUTCOME_CODES", "FIRST_NAMES"]
