"""SUMO vehicles as macrpo agents: the vehicle half of the SUMO adapter (libsumo).

`macrpo_sumo.SumoAdapter` owns one `Vehicles` when `[env.sumo.vehicles] max_agents > 0`; this
module knows which vehicles learn, gives them agent slots, applies their actions through SUMO's
speed control and computes their reward terms and episode metrics; their observation terms are
macrpo_sumo_vehicle_observations, the shield macrpo_sumo_shield and the box check
macrpo_sumo_collisions. The adapter calls it around every SUMO step and at the end of every
env step.

Units: seconds (s), metres (m), m/s, m/s^2 (acceleration), m/s^3 (jerk).

Lives: the scenario picks the vehicles that learn (by vehicle type, flow or route, then a
share of those: the penetration rate). A picked vehicle that departs in agent time takes the
lowest free slot `vehicle_<k>` and is an agent from then (joined, with its first observation,
at the end of the env step in which it departed; it acts from the next one) until it arrives
(terminated), collides (terminated), is teleported (truncated: SUMO moved it, its trip goes
on outside the agent's control) or the episode ends (truncated). A slot freed in an env step is
free from the next one (the env trait's rule); a picked vehicle that finds no free slot is
driven by SUMO for its whole trip and counted in the `unslotted` metric. Vehicles on the road
when the warm-up ends never learn. Whether a vehicle is picked depends only on the episode
seed and its id (a hash), so a baseline run on the same seeds picks the same vehicles.

Actions, each for one action interval (a multiple of the step length):
- continuous: one number in [-1, 1] (clipped), the acceleration as a share of `max_accel`
  (> 0) or of `max_decel` (< 0);
- discrete: 0 keep the speed, 1 accelerate (`discrete_accel`), 2 brake (`discrete_decel`),
  with `lane_change` also 3 change left, 4 change right (masked out where there is no lane);
- applied by `vehicle.setSpeed` at every SUMO step of the interval (speed + acceleration x
  step, within 0 and the vehicle's allowed speed: the lane's limit times its speed factor).
  `safety = "sumo"` keeps SUMO's speed checks (speed mode 31: safe speed, acceleration bounds,
  right of way, red lights): SUMO lowers a speed that is not safe, so a policy cannot cause a
  collision by its speed. `safety = "junction"` (speed mode 23) keeps the safe speed to the
  vehicle ahead, the acceleration bounds and red lights, but not the right of way: when to
  enter the junction (and whom to yield to) is the policy's call. `safety = "off"` (speed
  mode 32) turns every check off, right of way inside the junction included: the policy's
  speed is the vehicle's, and collisions are the policy's.
  `safety = "shield"` is `junction` with a safety layer of the adapter's own on the entry (a
  shield, as in safe RL): the policy drives, and the shield changes its speed only where the
  entry would be unsafe. Before each step it asks whether, at the speed the action asks for,
  the vehicle could still stop before the junction after the step (braking at its type's
  `decel`). If it could not (the vehicle would commit to entering), every foe it must yield to
  (SUMO's junction foes, seen from both sides, less those before a red light they can still
  stop at) must reach their conflict point at least
  `shield_gap` seconds after the vehicle has left it, counting the foe accelerating at 2.6 m/s^2
  to its allowed speed and the vehicle at the accelerate action (`discrete_accel`, or
  `max_accel` when continuous) from the asked speed, over its exit distance plus its length,
  never faster than the junction's internal lanes allow (turns are slower than the road). If
  one would not, the speed becomes the fastest from which it can still stop at the line. Inside
  the junction the same holds at the point where a turn waits for oncoming traffic (SUMO's
  internal junction), for the conflicts past it. Once it has entered on the shield's word, the
  shield keeps it accelerating at least at that rate until it is through (never above SUMO's
  safe speed to the vehicle ahead). A step whose speed the shield changed
  is counted (metric `shield_steps`) and may be penalised (reward term `shield`).
- `control = "sumo"` (the `sumo-driver` baseline): the picked vehicles are agents as usual
  (observed, rewarded, measured) but SUMO's own driver model drives them; actions are ignored.

Choices the adapter makes where SUMO leaves the behaviour open:
- A collision is the learner's when it is the collider or the victim (SUMO's getCollisions);
  both vehicles' lives end, whatever `simulation.collision_action` then does to the vehicles.
- SUMO's junction check (`--collision.check-junctions`) misses some crossings: two vehicles
  driving straight across each other's paths on a priority junction overlap without a report
  (SUMO 1.28, measured in tests/python/test_sumo_vehicles.py), and at a step of 1 s two
  vehicles can pass through each other between two steps without overlapping at either. So the
  adapter also checks whether a learning vehicle's box (its length and width, at SUMO's
  position and angle) overlaps another vehicle's at any of four instants between the last
  step and this one (positions and headings interpolated linearly; at this step only for a
  vehicle that just departed): that is a collision too,
  counted once per pair. The vehicles stay on the road whatever `collision_action` says (the
  learner handed back to SUMO's driver): removing a vehicle inside a junction through libsumo
  (`vehicle.remove`) made SUMO 1.28 crash in its next step, a segmentation fault reproduced in
  the 123rd episode of a random-action loop, twice; SUMO's own collision removal does not.
- Reward terms are per action interval and signed so that more is better (minus time loss,
  minus jerk, ...); their weights multiply them. Arrival and collision are +1 / -1 once.
- Time loss (SUMO's getTimeLoss: time lost below the vehicle's ideal speed) excludes the
  departure delay, which a vehicle's own driving cannot change.
- Jerk is the change of the per-step acceleration (speed change / step) over one step, for
  learning and human-driven vehicles alike; the metric is the mean of its absolute value.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from typing import Any

import libsumo
import numpy as np
import numpy.typing as npt

from macrpo_adapter import (
    ACTIVE,
    EMPTY,
    JOINED,
    TERMINATED,
    TRUNCATED,
    Agent,
    AgentError,
    Mask,
    Observation,
    Space,
    box,
    discrete,
)
from macrpo_sumo_collisions import BoxCheck, Pair, Positions, positions
from macrpo_sumo_common import EMERGENCY_MARGIN, HALTING_SPEED, Config, VehicleMap, steps_of
from macrpo_sumo_metrics import VehicleInfo
from macrpo_sumo_shield import JunctionFoes, Shield
from macrpo_sumo_vehicle_observations import ObservationSettings, VehicleObserver, best_offset

#: SUMO's speed mode for each `vehicles.safety`.
SPEED_MODES = {"sumo": 31, "shield": 23, "junction": 23, "off": 32}


def pick_hash(seed: int, vid: str) -> float:
    """A number in [0, 1) from the episode seed and a vehicle id (BLAKE2b), uniform and
    independent across seeds and ids: a vehicle learns when it is below `share`."""
    digest = hashlib.blake2b(f"{seed}:{vid}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") / 2.0**64


class Life:
    """One learning vehicle's time as an agent."""

    __slots__ = ("accel", "acted", "committed", "decel", "dist_end", "dist_mark", "end", "jerk_n", "jerk_sum",
                 "last_mask", "last_obs", "max_speed", "reason", "route_length", "shielded", "shown", "slot", "start",
                 "sums", "terms", "tl_end", "tl_mark", "vid")

    def __init__(self, vid: str, slot: int, now: float) -> None:
        self.vid = vid
        self.slot = slot
        self.start = now
        self.acted = False          # it has been given an action (from the step after it joined)
        self.end = 0                # TERMINATED / TRUNCATED once its life ended
        self.reason = ""            # arrived, collision, teleported, horizon
        self.terms: dict[str, float] = {}  # term -> value in the current interval
        self.sums: dict[str, float] = {}   # term -> sum over the life
        self.tl_mark = 0.0          # time loss (s) at the last decision
        self.dist_mark = 0.0        # odometer (m) at the last decision
        self.last_obs: Observation | None = None
        self.last_mask: Mask | None = None
        self.shown: list[tuple[str, float]] = []  # (term, value) of the last interval (recordings)
        self.tl_end: float | None = None    # time loss (s) and odometer (m) when the life ended
        self.dist_end: float | None = None
        self.accel = 0.0            # chosen acceleration (m/s^2) for this interval
        self.jerk_sum = 0.0
        self.jerk_n = 0
        self.route_length = 1.0
        self.max_speed = 13.9
        self.decel = 4.5
        self.shielded = False       # the shield changed its speed in this interval
        self.committed = ""         # the lane from which the shield let it enter the junction


class Vehicles:
    """The learning vehicles of one SUMO simulation (see the module doc); `cfg` is
    `[env.sumo.vehicles]` with max_agents > 0."""

    def __init__(self, cfg: Config, step_length: float) -> None:
        self.max_agents = int(cfg["max_agents"])
        sel = cfg["select"]
        self._types, self._flows, self._routes = set(sel["types"]), set(sel["flows"]), set(sel["routes"])
        self.share = float(cfg["share"])
        self.control = str(cfg["control"])
        self.discrete = cfg["action"] == "discrete"
        self.step_length = step_length
        self.action_interval = float(cfg["action_interval"])
        self.n_sub = steps_of(self.action_interval, step_length)
        self.max_accel = float(cfg["max_accel"])
        self.max_decel = float(cfg["max_decel"])
        self.discrete_accel = float(cfg["discrete_accel"])
        self.discrete_decel = float(cfg["discrete_decel"])
        self.lane_change = bool(cfg["lane_change"])
        self.speed_mode = SPEED_MODES[cfg["safety"]]
        self.weights = {t: float(w) for t, w in cfg["reward"].items()}
        self.foes = JunctionFoes(float(cfg["observe_distance"]))
        self.observer = VehicleObserver(cfg["observation"], ObservationSettings.of(cfg), self.foes)
        # The acceleration the shield counts on for clearing a junction, and then enforces.
        shield_accel = self.discrete_accel if self.discrete else self.max_accel
        self.shield = Shield(step_length, shield_accel, float(cfg["shield_gap"]), self.foes) \
            if cfg["safety"] == "shield" else None
        self.slots = [f"vehicle_{k}" for k in range(self.max_agents)]
        self.n_actions = (5 if self.lane_change else 3) if self.discrete else 0
        self.lives: list[Life | None] = [None] * self.max_agents
        self.by_vid: dict[str, Life] = {}

    # -- spaces --------------------------------------------------------------------------------

    def spaces(self) -> tuple[list[Space], list[Space]]:
        """(observation spaces, action spaces) of the slots."""
        act = discrete(self.n_actions) if self.discrete else box([-1.0], [1.0])
        return [self.observer.space()] * self.max_agents, [act] * self.max_agents

    # -- episodes ------------------------------------------------------------------------------

    def reset(self, seed: int, vinfo: Mapping[str, VehicleInfo]) -> None:
        """A new episode: every slot empty; `seed` picks the learning vehicles (with their ids).
        `vinfo`: the adapter's {vid: (decel, max speed, length, width, height)} of vehicles on the
        road (kept up to date by it)."""
        self._vinfo = vinfo
        self._box = BoxCheck()                      # vehicle pairs whose boxes overlapped
        self._seed = int(seed) & 0xFFFFFFFF
        self.lives = [None] * self.max_agents        # the slot's current life
        self.history: list[Life] = []                # every life of the episode
        self.by_vid = {}                             # vid -> its life while it is an agent
        self.learners: set[str] = set()              # every vid that was an agent this episode
        self._joined: list[int] = []                 # slots that joined in the current env step
        self._freed: set[int] = set()                # slots freed in the current env step
        self.unslotted = 0
        self.picked = 0
        self.shield_steps = 0                        # learner steps whose speed the shield changed
        self._accel_prev: dict[str, float] = {}      # vid -> last per-step acceleration (m/s^2)
        self._jerk = {"learning": [0.0, 0], "human": [0.0, 0]}
        self._collisions_with_learner = 0
        self._sumo_pairs: set[Pair] = set()          # vehicle pairs SUMO reported colliding
        self._cached_positions: tuple[VehicleMap, Positions] | None = None
        self.last_step = False                       # the adapter sets it for the episode's last env step
        self._shown: list[list[tuple[str, float]]] = [[] for _ in range(self.max_agents)]

    def picks(self, vid: str) -> bool:
        """Whether vehicle `vid` is one the scenario lets learn (type, flow or route, then share)."""
        if self._types or self._flows or self._routes:
            ok = False
            if self._types and libsumo.vehicle.getTypeID(vid) in self._types:
                ok = True
            if not ok and self._flows and vid.rpartition(".")[0] in self._flows:
                ok = True
            if not ok and self._routes and libsumo.vehicle.getRouteID(vid) in self._routes:
                ok = True
            if not ok:
                return False
        if self.share >= 1.0:
            return True
        return pick_hash(self._seed, vid) < self.share

    def departed(self, vid: str, now: float) -> None:
        """A vehicle departed in agent time: it becomes an agent if it is picked and a slot is
        free, unless this is the episode's last env step (a life that joins must act once)."""
        if self.last_step or not self.picks(vid):
            return
        self.picked += 1
        slot = next((k for k in range(self.max_agents) if self.lives[k] is None and k not in self._freed), None)
        if slot is None:
            self.unslotted += 1
            return
        life = Life(vid, slot, now)
        vt = libsumo.vehicle.getTypeID(vid)
        life.decel = libsumo.vehicletype.getDecel(vt)
        life.max_speed = libsumo.vehicletype.getMaxSpeed(vt)
        edges = libsumo.vehicle.getRoute(vid)
        life.route_length = max(1.0, sum(libsumo.lane.getLength(f"{e}_0") for e in edges))
        life.tl_mark = libsumo.vehicle.getTimeLoss(vid)
        life.dist_mark = libsumo.vehicle.getDistance(vid)
        if self.control == "agents":
            libsumo.vehicle.setSpeedMode(vid, self.speed_mode)
        self.lives[slot] = life
        self.by_vid[vid] = life
        self.learners.add(vid)
        self.history.append(life)
        self._joined.append(slot)

    def _end(self, life: Life, flag: int, reason: str) -> None:
        if life.end:
            return
        life.end = flag
        life.reason = reason
        self.by_vid.pop(life.vid, None)
        # Its time loss and odometer now: the last interval's terms stop here (an arrived or
        # removed vehicle is still queryable in this step).
        try:
            life.tl_end = libsumo.vehicle.getTimeLoss(life.vid)
            life.dist_end = libsumo.vehicle.getDistance(life.vid)
        except libsumo.TraCIException:
            life.tl_end, life.dist_end = life.tl_mark, life.dist_mark

    def _term(self, life: Life, name: str, value: float) -> None:
        if name in self.weights:
            life.terms[name] = life.terms.get(name, 0.0) + value

    def before_sumo_step(self, res: VehicleMap) -> None:
        """Sets the speeds of the learners that act (control = agents): this step's speed plus the
        chosen acceleration times the step length, within [0, the vehicle's allowed speed] (the
        lane's limit times its speed factor; an action never asks for more)."""
        if self.control != "agents":
            return
        dt = self.step_length
        set_speed, allowed = libsumo.vehicle.setSpeed, libsumo.vehicle.getAllowedSpeed
        for life in self.by_vid.values():
            if not life.acted or life.end:
                continue
            r = res.get(life.vid)
            if r is None or not r[1]:
                continue
            speed = min(max(0.0, r[0] + life.accel * dt), allowed(life.vid))
            if self.shield is not None:
                life.shielded = False
                speed = self.shield.speed(life, r[0], speed, res)
                if life.shielded:
                    self.shield_steps += 1
                    if "shield" in self.weights:
                        life.terms["shield"] = -1.0  # at most once per interval
            set_speed(life.vid, speed)

    def after_sumo_step(self, prev: VehicleMap, res: VehicleMap, arrived: Sequence[str], teleported: Sequence[str],
                        collisions: Sequence[Any]) -> None:
        """Ends the lives SUMO ended in this step and accumulates the per-step terms and jerk."""
        dt = self.step_length
        by_vid = self.by_vid
        for c in collisions:
            self._sumo_pairs.add((min(c.collider, c.victim), max(c.collider, c.victim)))
            hit = [by_vid.get(c.collider), by_vid.get(c.victim)]
            if any(hit):
                self._collisions_with_learner += 1
            for life in hit:
                if life is not None and not life.end:
                    self._term(life, "collision", -1.0)
                    self._end(life, TERMINATED, "collision")
        for vid in arrived:
            life = by_vid.get(vid)
            if life is not None and not life.end:
                self._term(life, "arrival", 1.0)
                self._end(life, TERMINATED, "arrived")
        for vid in teleported:
            life = by_vid.get(vid)
            if life is not None and not life.end:
                self._end(life, TRUNCATED, "teleported")
        self._cached_positions = None
        if by_vid:
            pos = positions(res)
            self._cached_positions = (res, pos)
            self._box.check(pos, by_vid, self._vinfo, self._sumo_pairs, self._box_collision)
        # Per-step kinematics of every vehicle (jerk metrics), and the learners' step terms.
        accel_prev = self._accel_prev
        accel_now = {}
        jl, jh = self._jerk["learning"], self._jerk["human"]
        learners = by_vid  # a vehicle's jerk is a learner's while it is an agent
        for vid, r in res.items():
            p = prev.get(vid)
            if p is None or not r[1]:
                continue
            a = (r[0] - p[0]) / dt
            accel_now[vid] = a
            a0 = accel_prev.get(vid)
            if a0 is not None:
                j = abs(a - a0) / dt
                if vid in learners:
                    jl[0] += j
                    jl[1] += 1
                else:
                    jh[0] += j
                    jh[1] += 1
            life = by_vid.get(vid)
            if life is None or life.end:
                continue
            if a0 is not None:
                life.jerk_sum += abs(a - a0) / dt
                life.jerk_n += 1
                self._term(life, "jerk", -abs(a - a0) / dt * dt / self.action_interval)
            self._term(life, "acceleration", -(a * a) * dt / self.action_interval)
            if r[0] < HALTING_SPEED:
                self._term(life, "waiting", -dt)
            if (p[0] - r[0]) > (life.decel + EMERGENCY_MARGIN) * dt and "emergency_braking" in self.weights:
                life.terms["emergency_braking"] = -1.0  # at most once per interval
        self._accel_prev = accel_now

    def _box_collision(self, vid: str, other: str) -> None:
        """The box check found learner `vid` and vehicle `other` overlapping: a collision."""
        self._collisions_with_learner += 1
        for hit in (self.by_vid.get(vid), self.by_vid.get(other)):
            if hit is not None and not hit.end:
                self._term(hit, "collision", -1.0)
                self._end(hit, TERMINATED, "collision")

    # -- actions -------------------------------------------------------------------------------

    def mask(self, life: Life) -> Mask | None:
        """A discrete learner's allowed actions (a lane change only where there is a lane)."""
        if not self.discrete:
            return None
        m = np.ones(self.n_actions, dtype=bool)
        if self.lane_change:
            try:
                road = libsumo.vehicle.getRoadID(life.vid)
                lane = libsumo.vehicle.getLaneIndex(life.vid)
                n = libsumo.edge.getLaneNumber(road) if road and not road.startswith(":") else 0
            except libsumo.TraCIException:  # gone (removed in this step)
                lane, n = -1, 0
            if lane < 0 or n == 0:  # inside a junction, off the road
                m[3:] = False
            else:
                m[3] = lane + 1 < n
                m[4] = lane > 0
        return m

    def apply(self, actions: npt.NDArray[np.float64], first: int, stride: int) -> None:
        """Reads the slots' actions (`stride` numbers per agent from index `first`), checks them and
        stores each acting learner's acceleration; lane changes are requested at once."""
        for k, life in enumerate(self.lives):
            if life is None:
                continue
            name = self.slots[k]
            v = actions[first + k * stride]
            if not math.isfinite(v):
                raise AgentError(name, f"action {v} is not a number")
            if self.discrete:
                if v != int(v) or not 0 <= v < self.n_actions:
                    raise AgentError(name, f"action {v} is not in Discrete({self.n_actions})")
                i = int(v)
                if life.last_mask is not None and not life.last_mask[i]:
                    raise AgentError(name, f"action {i} is masked out (allowed: "
                                           f"{np.flatnonzero(life.last_mask).tolist()})")
                accel = {0: 0.0, 1: self.discrete_accel, 2: -self.discrete_decel}.get(i, 0.0)
                if i >= 3 and self.control == "agents" and not life.end:
                    libsumo.vehicle.changeLaneRelative(life.vid, 1 if i == 3 else -1, self.action_interval)
            else:
                v = min(1.0, max(-1.0, v))
                accel = v * (self.max_accel if v > 0 else self.max_decel)
            life.accel = accel
            life.acted = True

    # -- results of an env step ----------------------------------------------------------------

    def _observe(self, life: Life, res: VehicleMap, pos: Positions | None) -> Observation:
        return self.observer.observe(life.vid, life.route_length, life.last_obs, res, pos)

    def finish(self, res: VehicleMap, episode_over: bool) -> list[Agent]:
        """Per slot, its part of the env step that just ended, then frees the slots whose life
        ended. `episode_over`: the horizon is reached (lives still going are truncated)."""
        pos = None
        if self.observer.needs_positions:
            cached = self._cached_positions
            # The box check read them after the last SUMO step, unless a vehicle was removed since.
            pos = cached[1] if cached is not None and cached[0] is res else positions(res)
        out: list[Agent] = []
        self._shown = [[] for _ in self.lives]
        joined = set(self._joined)
        for k, life in enumerate(self.lives):
            if life is None:
                out.append(EMPTY)
                continue
            if k in joined:
                obs = self._observe(life, res, pos)
                life.last_obs = obs
                life.last_mask = self.mask(life)
                if not life.end:  # its terms start with its first action; an end it met is kept
                    life.terms = {}
                    life.tl_mark = libsumo.vehicle.getTimeLoss(life.vid)
                    life.dist_mark = libsumo.vehicle.getDistance(life.vid)
                out.append(Agent(ACTIVE | JOINED, 0.0, obs, life.last_mask, life.vid))
                continue
            alive = life.vid in res
            if not life.end and not alive:
                self._end(life, TRUNCATED, "removed")  # taken off the road by other means (a hook)
            if not life.end and episode_over:
                self._end(life, TRUNCATED, "horizon")
            if life.end and life.tl_end is not None and life.dist_end is not None:
                tl, dist = life.tl_end, life.dist_end
            else:
                try:
                    tl = libsumo.vehicle.getTimeLoss(life.vid)
                    dist = libsumo.vehicle.getDistance(life.vid)
                except libsumo.TraCIException:
                    tl, dist = life.tl_mark, life.dist_mark
                    alive = False
            self._term(life, "time_loss", -(tl - life.tl_mark))
            if "progress" in self.weights:
                limit = life.max_speed
                if alive:
                    try:
                        limit = max(1.0, libsumo.vehicle.getAllowedSpeed(life.vid))
                    except libsumo.TraCIException:
                        pass
                self._term(life, "progress", (dist - life.dist_mark) / (limit * self.action_interval))
            if "lane_keeping" in self.weights and alive and not life.end:
                self._term(life, "lane_keeping", -float(abs(best_offset(life.vid))))
            life.tl_mark, life.dist_mark = tl, dist
            reward = sum(self.weights[t] * val for t, val in life.terms.items())
            for t, val in life.terms.items():
                life.sums[t] = life.sums.get(t, 0.0) + val
            life.shown = list(life.terms.items())
            life.terms = {}
            self._shown[k] = life.shown
            if life.end:
                last = life.last_obs if life.end == TERMINATED or not alive else self._observe(life, res, pos)
                out.append(Agent(ACTIVE | life.end, float(reward), last, life.last_mask))
                self.lives[k] = None
                self._freed.add(k)
                if self.control == "agents":
                    try:  # hand the vehicle back to SUMO's driver (a teleporting one too)
                        libsumo.vehicle.setSpeed(life.vid, -1.0)
                        libsumo.vehicle.setSpeedMode(life.vid, 31)
                    except libsumo.TraCIException:
                        pass
            else:
                obs = self._observe(life, res, pos)
                life.last_obs = obs
                life.last_mask = self.mask(life)
                out.append(Agent(ACTIVE, float(reward), obs, life.last_mask))
        return out

    def start_step(self) -> None:
        """Called before an env step's SUMO steps: slots freed in the last one are free again."""
        self._joined = []
        self._freed = set()

    def reward_terms(self) -> list[list[tuple[str, float]]]:
        """Per slot: [(term, value)] of the last interval (a life that ended in it keeps its
        slot's terms until the next interval; empty for a slot never used)."""
        return list(self._shown)

    # -- metrics -------------------------------------------------------------------------------

    def box_only_collisions(self) -> int:
        """Collisions the box check found that SUMO never reported (both counted once)."""
        return len(self._box.pairs - self._sumo_pairs)

    def metrics(self, window_time_loss: Mapping[str, float]) -> dict[str, float]:
        """Episode metrics of the vehicles. `window_time_loss`: {vid: time loss s} of every vehicle
        whose intended departure lies in the episode's window."""
        lives = self.history
        ended = [l for l in lives if l.reason in ("arrived", "collision", "teleported")]
        arrived = sum(1 for l in lives if l.reason == "arrived")
        learn_tl = [window_time_loss[l.vid] for l in lives if l.vid in window_time_loss]
        human_tl = [tl for v, tl in window_time_loss.items() if v not in self.learners]
        jl, jh = self._jerk["learning"], self._jerk["human"]
        nan = float("nan")
        m = {
            "vehicle_lives": float(len(lives)),
            "vehicle_arrival_rate": arrived / len(ended) if ended else nan,
            "vehicle_collisions": float(sum(1 for l in lives if l.reason == "collision")),
            "vehicle_teleports": float(sum(1 for l in lives if l.reason == "teleported")),
            "collisions_with_learners": float(self._collisions_with_learner),
            "box_collisions": float(self.box_only_collisions()),
            "learning_time_loss_s": float(np.mean(learn_tl)) if learn_tl else nan,
            "human_time_loss_s": float(np.mean(human_tl)) if human_tl else nan,
            "learning_jerk": jl[0] / jl[1] if jl[1] else nan,
            "human_jerk": jh[0] / jh[1] if jh[1] else nan,
            "unslotted": float(self.unslotted),
        }
        if self.shield is not None:
            m["shield_steps"] = float(self.shield_steps)
        for t in self.weights:
            m[f"reward_vehicle_{t}"] = float(np.mean([l.sums.get(t, 0.0) for l in lives])) if lives else nan
        return m
