"""SUMO vehicles as macrpo agents: the vehicle half of the SUMO adapter (libsumo).

`macrpo_sumo.SumoAdapter` owns one `Vehicles` when `[env.sumo.vehicles] max_agents > 0`; this
module knows which vehicles learn, gives them agent slots, applies their actions through SUMO's
speed control and computes their observations, reward terms and episode metrics. The adapter
calls it around every SUMO step and at the end of every env step.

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
  step, within 0 and the vehicle's allowed speed: the lane's limit times its speed factor). `safety = "sumo"` keeps SUMO's speed checks (speed mode 31: safe
  speed, acceleration bounds, right of way, red lights): SUMO lowers a speed that is not safe,
  so a policy cannot cause a collision by its speed. `safety = "junction"` (speed mode 23)
  keeps the safe speed to the vehicle ahead, the acceleration bounds and red lights, but not
  the right of way: when to enter the junction (and whom to yield to) is the policy's call.
  `safety = "off"` (speed mode 32) turns
  every check off, right of way inside the junction included: the policy's speed is the
  vehicle's, and collisions are the policy's.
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
  (SUMO 1.28, measured in tests/python/sumo_vehicle_checks.py), and at a step of 1 s two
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

import hashlib
import math

import libsumo
import numpy as np

ACTIVE, TERMINATED, TRUNCATED, JOINED = 1, 2, 4, 8

OBS_TERMS = ("speed", "acceleration", "lane", "route", "junction", "conflicts", "signal", "neighbours")
REWARD_TERMS = ("progress", "time_loss", "arrival", "collision", "emergency_braking", "jerk", "acceleration",
                "waiting", "lane_keeping", "shield")
ACTIONS = ("continuous", "discrete")
SAFETY = {"sumo": 31, "shield": 23, "junction": 23, "off": 32}
VEHICLE_CONTROLS = ("agents", "sumo")
HALTING_SPEED = 0.1
EMERGENCY_MARGIN = 1e-3

DEFAULTS = {
    "max_agents": 0,
    "select": {"types": [], "flows": [], "routes": []},
    "share": 1.0,
    "control": "agents",
    "action": "continuous",
    "action_interval": 1.0,
    "max_accel": 2.6,
    "max_decel": 4.5,
    "discrete_accel": 2.0,
    "discrete_decel": 3.0,
    "lane_change": False,
    "safety": "sumo",
    "shield_gap": 1.0,
    "observation": list(OBS_TERMS),
    "observe_distance": 100.0,
    "neighbours": 4,
    "neighbour_radius": 50.0,
    "conflicts": 2,
    "reward": {"time_loss": 1.0, "arrival": 1.0, "collision": 10.0, "emergency_braking": 1.0},
}

#: Numbers each observation term adds (neighbours and conflicts per entry).
_TERM_WIDTH = {"speed": 1, "acceleration": 1, "lane": 3, "route": 2, "junction": 2, "signal": 5}
_CONFLICT_WIDTH = 7
#: Seconds that scale the times to a conflict point (a time of 10 s or more reads 1).
TIME_SCALE = 10.0
_NEIGHBOUR_WIDTH = 7


def pick_hash(seed, vid):
    """A number in [0, 1) from the episode seed and a vehicle id (BLAKE2b), uniform and
    independent across seeds and ids: a vehicle learns when it is below `share`."""
    digest = hashlib.blake2b(f"{seed}:{vid}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") / 2.0**64


#: The acceleration (m/s^2) the shield assumes of a foe that approaches (SUMO's default 2.6).
_FOE_ACCEL = 2.6


def _time_to_cover(dist, v, accel, v_max):
    """Seconds to drive `dist` m from speed `v`, accelerating at `accel` up to `v_max`."""
    if dist <= 0.0:
        return 0.0
    v = min(v, v_max)
    t_max = (v_max - v) / accel          # until the top speed
    d_max = v * t_max + 0.5 * accel * t_max * t_max
    if dist <= d_max:
        return (-v + math.sqrt(v * v + 2.0 * accel * dist)) / accel
    return t_max + (dist - d_max) / v_max


def _errors():
    # The adapter's error types and number checks live in macrpo_sumo, which imports this module
    # (so they are looked up when a Vehicles is made, by then both modules are loaded).
    import macrpo_sumo

    return macrpo_sumo


def _boxes_overlap(p, c1, s1, dim1, q, c2, s2, dim2):
    """Whether two oriented boxes overlap (separating axes): centres p, q, heading cosines and
    sines, (length, width) each."""
    d = q - p
    for ux, uy in ((c1, s1), (-s1, c1), (c2, s2), (-s2, c2)):
        r1 = dim1[0] / 2 * abs(c1 * ux + s1 * uy) + dim1[1] / 2 * abs(-s1 * ux + c1 * uy)
        r2 = dim2[0] / 2 * abs(c2 * ux + s2 * uy) + dim2[1] / 2 * abs(-s2 * ux + c2 * uy)
        if abs(d[0] * ux + d[1] * uy) > r1 + r2:
            return False
    return True


class _Life:
    """One learning vehicle's time as an agent."""

    __slots__ = ("vid", "slot", "start", "acted", "end", "reason", "terms", "sums", "tl_mark", "dist_mark",
                 "last_obs", "last_mask", "shown", "accel", "tl_end", "dist_end", "jerk_sum", "jerk_n", "route_length", "max_speed", "decel", "shielded", "committed")

    def __init__(self, vid, slot, now):
        self.vid = vid
        self.slot = slot
        self.start = now
        self.acted = False          # it has been given an action (from the step after it joined)
        self.end = 0                # TERMINATED / TRUNCATED once its life ended
        self.reason = ""            # arrived, collision, teleported, horizon
        self.terms = {}             # term -> value in the current interval
        self.sums = {}              # term -> sum over the life
        self.tl_mark = 0.0          # time loss (s) at the last decision
        self.dist_mark = 0.0        # odometer (m) at the last decision
        self.last_obs = None
        self.last_mask = None
        self.shown = []             # [(term, value)] of the last interval (recordings)
        self.tl_end = None          # time loss (s) and odometer (m) when the life ended
        self.dist_end = None
        self.accel = 0.0            # chosen acceleration (m/s^2) for this interval
        self.jerk_sum = 0.0
        self.jerk_n = 0
        self.route_length = 1.0
        self.max_speed = 13.9
        self.decel = 4.5
        self.shielded = False       # the shield changed its speed in this interval
        self.committed = ""         # the lane from which the shield let it enter the junction


class Vehicles:
    """The learning vehicles of one SUMO simulation (see the module doc)."""

    def __init__(self, cfg, step_length):
        e = _errors()
        self._e = e
        v = e._merge(DEFAULTS, cfg, "vehicles")
        sel = e._merge(DEFAULTS["select"], v["select"], "vehicles.select")
        self.max_agents = v["max_agents"]
        if isinstance(self.max_agents, bool) or not isinstance(self.max_agents, int) or self.max_agents < 0:
            raise e.SumoConfigError(f"vehicles.max_agents: expected a whole number >= 0, got {self.max_agents!r}")
        if self.max_agents == 0:
            return  # no vehicle learns: the other settings are not used, so not checked
        for key in ("types", "flows", "routes"):
            if not isinstance(sel[key], list) or not all(isinstance(x, str) and x for x in sel[key]):
                raise e.SumoConfigError(f"vehicles.select.{key}: expected a list of ids")
        self._types, self._flows, self._routes = set(sel["types"]), set(sel["flows"]), set(sel["routes"])
        self.share = e._number(v["share"], "vehicles.share")
        if not 0.0 < self.share <= 1.0:
            raise e.SumoConfigError(f"vehicles.share: must be in (0, 1], got {self.share:g}")
        if v["control"] not in VEHICLE_CONTROLS:
            raise e.SumoConfigError(f"vehicles.control: `{v['control']}` is not one of {', '.join(VEHICLE_CONTROLS)}")
        self.control = v["control"]
        if v["action"] not in ACTIONS:
            raise e.SumoConfigError(f"vehicles.action: `{v['action']}` is not one of {', '.join(ACTIONS)}")
        self.discrete = v["action"] == "discrete"
        self.step_length = step_length
        self.action_interval = e._number(v["action_interval"], "vehicles.action_interval", positive=True)
        self.n_sub = e._multiple(self.action_interval, step_length, "vehicles.action_interval")
        self.max_accel = e._number(v["max_accel"], "vehicles.max_accel", positive=True)
        self.max_decel = e._number(v["max_decel"], "vehicles.max_decel", positive=True)
        self.discrete_accel = e._number(v["discrete_accel"], "vehicles.discrete_accel", positive=True)
        self.discrete_decel = e._number(v["discrete_decel"], "vehicles.discrete_decel", positive=True)
        if not isinstance(v["lane_change"], bool):
            raise e.SumoConfigError(f"vehicles.lane_change: expected true or false, got {v['lane_change']!r}")
        self.lane_change = v["lane_change"]
        if self.lane_change and not self.discrete:
            raise e.SumoConfigError("vehicles.lane_change: needs vehicles.action = \"discrete\"")
        if v["safety"] not in SAFETY:
            raise e.SumoConfigError(f"vehicles.safety: `{v['safety']}` is not one of {', '.join(SAFETY)}")
        self.speed_mode = SAFETY[v["safety"]]
        self.shield = v["safety"] == "shield"
        self.shield_gap = e._number(v["shield_gap"], "vehicles.shield_gap")
        # The acceleration the shield counts on for clearing a junction, and then enforces.
        self.shield_accel = self.discrete_accel if self.discrete else self.max_accel
        if self.shield_gap < 0.0:
            raise e.SumoConfigError(f"vehicles.shield_gap: must be >= 0 s, got {self.shield_gap:g}")
        obs = list(v["observation"])
        for t in obs:
            if t not in OBS_TERMS:
                raise e.SumoConfigError(f"vehicles.observation: unknown term `{t}` (terms: {', '.join(OBS_TERMS)})")
        if len(set(obs)) != len(obs):
            raise e.SumoConfigError("vehicles.observation: a term is listed twice")
        if not obs:
            raise e.SumoConfigError("vehicles.observation: is empty: a vehicle must observe something")
        self.obs_terms = obs
        self.distance = e._number(v["observe_distance"], "vehicles.observe_distance", positive=True)
        self.radius = e._number(v["neighbour_radius"], "vehicles.neighbour_radius", positive=True)
        for key in ("neighbours", "conflicts"):
            n = v[key]
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise e.SumoConfigError(f"vehicles.{key}: expected a whole number >= 1, got {n!r}")
        self.n_neighbours, self.n_conflicts = v["neighbours"], v["conflicts"]
        if not isinstance(v["reward"], dict) or not v["reward"]:
            raise e.SumoConfigError("vehicles.reward: expected a table {term: weight} with at least one term")
        self.weights = {}
        for t, w in v["reward"].items():
            if t not in REWARD_TERMS:
                raise e.SumoConfigError(f"vehicles.reward: unknown term `{t}` (terms: {', '.join(REWARD_TERMS)})")
            self.weights[t] = e._number(w, f"vehicles.reward.{t}")
        if "shield" in self.weights and not self.shield:
            raise e.SumoConfigError("vehicles.reward.shield: needs vehicles.safety = \"shield\"")
        width = 0
        for t in obs:
            width += {"conflicts": _CONFLICT_WIDTH * self.n_conflicts,
                      "neighbours": _NEIGHBOUR_WIDTH * self.n_neighbours}.get(t, _TERM_WIDTH.get(t, 0))
        self.obs_width = width
        self.slots = [f"vehicle_{k}" for k in range(self.max_agents)]
        self.n_actions = (5 if self.lane_change else 3) if self.discrete else 0
        self._episode = None

    # -- spaces --------------------------------------------------------------------------------

    def spaces(self, bound):
        """(observation spaces, action spaces) of the slots, JSON form; `bound` writes infinities."""
        low = []
        high = []
        for t in self.obs_terms:
            n = {"conflicts": _CONFLICT_WIDTH * self.n_conflicts,
                 "neighbours": _NEIGHBOUR_WIDTH * self.n_neighbours}.get(t, _TERM_WIDTH.get(t, 0))
            lo = {"acceleration": -3.0, "lane": -1.0, "conflicts": -1.0, "neighbours": -2.0}.get(t, 0.0)
            hi = {"acceleration": 3.0, "speed": 2.0, "neighbours": 2.0}.get(t, 1.0)
            low += [lo] * n
            high += [hi] * n
        obs = {"kind": "box", "shape": [len(low)], "low": [bound(x) for x in low], "high": [bound(x) for x in high]}
        if self.discrete:
            act = {"kind": "discrete", "n": self.n_actions}
        else:
            act = {"kind": "box", "shape": [1], "low": [-1.0], "high": [1.0]}
        return [obs] * self.max_agents, [act] * self.max_agents

    # -- episodes ------------------------------------------------------------------------------

    def reset(self, seed, t0, t_end, vinfo):
        """A new episode: every slot empty; `seed` picks the learning vehicles (with their ids).
        `vinfo`: the adapter's {vid: (decel, max speed, length, width, height)} of vehicles on the
        road (kept up to date by it)."""
        self._vinfo = vinfo
        self._pairs = set()                          # vehicle pairs whose boxes overlapped
        self._prev_boxes = {}                        # vid -> (centre, cos, sin) at the last step
        self.overlaps = 0                            # collisions found by the box check alone
        self._seed = int(seed) & 0xFFFFFFFF
        self._t0, self._t_end = t0, t_end
        self.lives = [None] * self.max_agents        # the slot's current life
        self.history = []                            # every life of the episode
        self.by_vid = {}                             # vid -> its life while it is an agent
        self.learners = set()                        # every vid that was an agent this episode
        self._joined = []                            # slots that joined in the current env step
        self._freed = set()                          # slots freed in the current env step
        self.unslotted = 0
        self.picked = 0
        self.shield_steps = 0                        # learner steps whose speed the shield changed
        self._accel_prev = {}                        # vid -> last per-step acceleration (m/s^2)
        self._jerk = {"learning": [0.0, 0], "human": [0.0, 0]}
        self._collisions_with_learner = 0
        self._sumo_pairs = set()                     # vehicle pairs SUMO reported colliding
        self.last_step = False                       # the adapter sets it for the episode's last env step
        self._shown = [[] for _ in range(self.max_agents)]
        self._episode = True

    def picks(self, vid):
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

    def departed(self, vid, now):
        """A vehicle departed in agent time: it becomes an agent if it is picked and a slot is
        free, unless this is the episode's last env step (a life that joins must act once)."""
        if self.last_step or not self.picks(vid):
            return
        self.picked += 1
        slot = next((k for k in range(self.max_agents) if self.lives[k] is None and k not in self._freed), None)
        if slot is None:
            self.unslotted += 1
            return
        life = _Life(vid, slot, now)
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

    def _end(self, life, flag, reason):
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

    def _term(self, life, name, value):
        if name in self.weights:
            life.terms[name] = life.terms.get(name, 0.0) + value

    def before_sumo_step(self, res):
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
            if self.shield:
                life.shielded = False
                speed = self._shielded(life, r[0], speed, res)
                if life.shielded:
                    self.shield_steps += 1
                    if "shield" in self.weights:
                        life.terms["shield"] = -1.0  # at most once per interval
            set_speed(life.vid, speed)

    def _shielded(self, life, v, v_next, res):
        """The shield (`safety = "shield"`, see the module doc): the speed for this step."""
        vid = life.vid
        lane = libsumo.vehicle.getLaneID(vid)
        if not lane:
            return v_next
        dt = self.step_length
        inside = lane.startswith(":")
        # Having entered on the shield's word, it clears the junction at least as fast as the
        # shield counted on (never faster than SUMO's safe speed to the vehicle ahead).
        floor = min(v + self.shield_accel * dt, libsumo.vehicle.getAllowedSpeed(vid))
        # The end of this lane: the stop line, or inside the junction the point where a turn
        # waits for oncoming traffic (SUMO's internal junction), if it has one.
        d = libsumo.lane.getLength(lane) - libsumo.vehicle.getLanePosition(vid)
        foes = [(f[0], f[1], f[2], f[3], f[5]) for f in self._junction_foes(vid, res)
                if f[7] and f[4] > 0.0 and not self._stops_at_red(f[0], res)]
        if inside:
            # Only the conflicts past this lane's end can still be avoided by stopping there.
            foes = [f for f in foes if f[1] > d]
            if not foes:
                if life.committed and v_next < floor:
                    life.shielded = True
                    return floor
                return v_next
        b = life.decel
        # The fastest speed for this step after which it can still stop at the lane's end:
        # v dt + v^2 / 2b <= d.
        v_stop = b * (-dt + math.sqrt(dt * dt + 2.0 * max(0.0, d) / b))
        if v_next <= v_stop:
            if not inside:
                life.committed = ""
            return v_next  # it can still stop after this step: nothing decided yet
        length = libsumo.vehicle.getLength(vid)
        # Through the junction no faster than its internal lanes allow (a turn is slower than
        # the road: 8 m/s for the left turns of the shipped junction, against 13.9).
        factor = libsumo.vehicle.getSpeedFactor(vid)
        links = libsumo.vehicle.getNextLinks(vid)
        via = libsumo.lane.getMaxSpeed(links[0][4]) * factor if links and links[0][4] else math.inf
        ego_top = max(v_next, libsumo.vehicle.getAllowedSpeed(vid))
        for foe, _, foe_dist, exit_dist, ego_lane in foes:
            if foe_dist <= 0.0:
                break  # the foe is in the conflict area now
            foe_v = res[foe][0] if foe in res else 0.0
            t_foe = _time_to_cover(foe_dist, foe_v, _FOE_ACCEL, max(foe_v, libsumo.vehicle.getAllowedSpeed(foe)))
            top = min(ego_top, via, libsumo.lane.getMaxSpeed(ego_lane) * factor if ego_lane else math.inf)
            t_ego = _time_to_cover(max(0.0, exit_dist) + length, min(v_next, top), self.shield_accel, top)
            if t_foe < t_ego + self.shield_gap:
                break
        else:
            if foes:
                life.committed = lane
            elif not inside:
                life.committed = ""
            return v_next  # nobody to yield to comes within the gap: it may go on
        life.shielded = True
        if v * v / (2.0 * b) > d + 0.5:
            life.committed = lane  # too late to stop: through as fast as it may
            return max(v_next, floor)
        life.committed = ""
        return min(v_next, v_stop)

    def _stops_at_red(self, vid, res):
        """Whether vehicle `vid` is before a red light it can still stop at (braking at 9 m/s^2,
        SUMO's default emergency deceleration): getJunctionFoes' "must yield" is the junction's
        static rule and takes no account of the signals, so without this a vehicle on green would
        yield to foes waiting at red."""
        lane = res[vid][1] if vid in res else ""
        if not lane or lane.startswith(":"):
            return False
        links = libsumo.vehicle.getNextLinks(vid)
        if not links or links[0][5] != "r":
            return False
        v = res[vid][0]
        return v * v / (2.0 * 9.0) < libsumo.lane.getLength(lane) - libsumo.vehicle.getLanePosition(vid)

    def _junction_foes(self, vid, res):
        """SUMO's junction foes of vehicle `vid` (getJunctionFoes rows: foe id, own and the foe's
        distance to the conflict point, own and the foe's distance to leave the conflict area,
        own and the foe's lane, whether it must yield, whether the foe must), seen from both
        sides: a vehicle's own list can miss a foe whose list has it (a left turn from the minor
        road did not list the oncoming minor car it yields to; SUMO 1.28, measured), so the
        rows of every vehicle on the road are gathered once per step and mirrored."""
        table = getattr(self, "_foe_table", None)
        if table is None or table[0] is not res:
            rows = {}
            get = libsumo.vehicle.getJunctionFoes
            D = self.distance
            for v, r in res.items():
                if not r[1]:
                    continue
                try:
                    found = get(v, D)
                except libsumo.TraCIException:
                    continue
                for f in found:
                    rows.setdefault(v, {})[(f[0], f[5], f[6])] = tuple(f)
                    rows.setdefault(f[0], {}).setdefault((v, f[6], f[5]),
                                                         (v, f[2], f[1], f[4], f[3], f[6], f[5], f[8], f[7]))
            table = (res, {v: list(m.values()) for v, m in rows.items()})
            self._foe_table = table
        return table[1].get(vid, [])

    def after_sumo_step(self, prev, res, arrived, teleported, collisions):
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
            self._box_collisions(res)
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

    def _box_collisions(self, res):
        """Learning vehicles whose box overlaps another vehicle's between the last step and this
        one (see the module doc)."""
        positions = self._positions(res)
        self._cached_positions = (res, positions)
        ids, xy, heading, _ = positions
        prev = self._prev_boxes
        if not ids:
            self._prev_boxes = {}
            return
        dims = np.array([(self._vinfo.get(v) or (0, 0, 5.0, 1.8, 1.5))[2:4] for v in ids])
        c, s = np.cos(heading), np.sin(heading)
        centre = xy - np.stack([c, s], axis=1) * (dims[:, :1] / 2.0)
        self._prev_boxes = {v: (centre[i].copy(), c[i], s[i]) for i, v in enumerate(ids)}
        reach = np.hypot(dims[:, 0], dims[:, 1]) / 2.0
        index = {v: i for i, v in enumerate(ids)}

        def box_at(k, f):
            """Vehicle k's box (centre, cos, sin) a share f of the step after the last one."""
            last = prev.get(ids[k])
            if last is None or f >= 1.0:
                return centre[k], c[k], s[k]
            p = last[0] + f * (centre[k] - last[0])
            hc, hs = last[1] + f * (c[k] - last[1]), last[2] + f * (s[k] - last[2])
            n = math.hypot(hc, hs) or 1.0
            return p, hc / n, hs / n

        # Where each vehicle was at the last step (where it is now if it just departed).
        last_centre = np.array([prev[v][0] if v in prev else centre[k] for k, v in enumerate(ids)])
        for vid, life in list(self.by_vid.items()):
            i = index.get(vid)
            if i is None or life.end:
                continue
            # Closest approach of the centres over the step (relative motion taken as linear):
            # farther apart than the two bounding circles, two boxes cannot have touched.
            r1 = centre - centre[i]
            r0 = last_centre - last_centre[i]
            dr = r1 - r0
            f = np.clip(-(r0 * dr).sum(axis=1) / np.maximum((dr * dr).sum(axis=1), 1e-12), 0.0, 1.0)
            closest = np.hypot(*(r0 + f[:, None] * dr).T)
            near = np.flatnonzero(closest < reach + reach[i])
            for j in near:
                if j == i:
                    continue
                other = ids[j]
                pair = (min(vid, other), max(vid, other))
                if pair in self._pairs or pair in self._sumo_pairs:
                    continue
                hit_now = False
                # A vehicle that just departed has no last position (it was not on the road): a
                # pair with one is checked at this step only.
                both_moved = vid in prev and other in prev
                for f in (0.25, 0.5, 0.75, 1.0) if both_moved else (1.0,):
                    pi, ci, si = box_at(i, f)
                    pj, cj, sj = box_at(j, f)
                    if _boxes_overlap(pi, ci, si, dims[i], pj, cj, sj, dims[j]):
                        hit_now = True
                        break
                if not hit_now:
                    continue
                self._pairs.add(pair)
                self.overlaps += 1
                self._collisions_with_learner += 1
                for hit in (life, self.by_vid.get(other)):
                    if hit is not None and not hit.end:
                        self._term(hit, "collision", -1.0)
                        self._end(hit, TERMINATED, "collision")
                # The two stay on the road (SUMO's driver takes the learner back): removing a
                # vehicle inside a junction through libsumo made SUMO 1.28 crash in its next
                # step (a segmentation fault, reproduced; SUMO's own collision removal does not).
                break

    # -- actions -------------------------------------------------------------------------------

    def mask(self, life):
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

    def apply(self, actions, first, stride, agent_error):
        """Reads the slots' actions (`stride` numbers per agent from index `first`), checks them and
        stores each acting learner's acceleration; lane changes are requested at once."""
        a = np.asarray(actions, dtype=np.float64).ravel()
        for k, life in enumerate(self.lives):
            if life is None:
                continue
            name = self.slots[k]
            v = a[first + k * stride]
            if not math.isfinite(v):
                raise agent_error(name, f"action {v} is not a number")
            if self.discrete:
                if v != int(v) or not 0 <= v < self.n_actions:
                    raise agent_error(name, f"action {v} is not in Discrete({self.n_actions})")
                v = int(v)
                if life.last_mask is not None and not life.last_mask[v]:
                    raise agent_error(name, f"action {v} is masked out (allowed: "
                                            f"{np.flatnonzero(life.last_mask).tolist()})")
                accel = {0: 0.0, 1: self.discrete_accel, 2: -self.discrete_decel}.get(v, 0.0)
                if v >= 3 and self.control == "agents" and not life.end:
                    libsumo.vehicle.changeLaneRelative(life.vid, 1 if v == 3 else -1, self.action_interval)
            else:
                v = min(1.0, max(-1.0, v))
                accel = v * (self.max_accel if v > 0 else self.max_decel)
            life.accel = accel
            life.acted = True

    # -- results of an env step ----------------------------------------------------------------

    def finish(self, now, res, episode_over):
        """Per slot `(flags, reward, obs, mask, life)` of the env step that just ended, then frees
        the slots whose life ended. `episode_over`: the horizon is reached (lives still going
        are truncated)."""
        positions = None
        if "neighbours" in self.obs_terms:
            cached = getattr(self, "_cached_positions", None)
            # The box check read them after the last SUMO step, unless a vehicle was removed since.
            positions = cached[1] if cached is not None and cached[0] is res else \
                self._positions(res)
        out = []
        self._shown = [[] for _ in self.lives]
        joined = set(self._joined)
        for k, life in enumerate(self.lives):
            if life is None:
                out.append((0, 0.0, None, None, None))
                continue
            if k in joined:
                obs = self._observe(life, res, positions)
                life.last_obs = obs
                life.last_mask = self.mask(life)
                if not life.end:  # its terms start with its first action; an end it met is kept
                    life.terms = {}
                    life.tl_mark = libsumo.vehicle.getTimeLoss(life.vid)
                    life.dist_mark = libsumo.vehicle.getDistance(life.vid)
                out.append((ACTIVE | JOINED, 0.0, obs, life.last_mask, life.vid))
                continue
            alive = life.vid in res
            if not life.end and not alive:
                self._end(life, TRUNCATED, "removed")  # taken off the road by other means (a hook)
            if not life.end and episode_over:
                self._end(life, TRUNCATED, "horizon")
            if life.end and life.tl_end is not None:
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
                self._term(life, "lane_keeping", -float(abs(self._best_offset(life.vid))))
            life.tl_mark, life.dist_mark = tl, dist
            reward = sum(self.weights[t] * val for t, val in life.terms.items())
            for t, val in life.terms.items():
                life.sums[t] = life.sums.get(t, 0.0) + val
            life.shown = list(life.terms.items())
            life.terms = {}
            self._shown[k] = life.shown
            if life.end:
                obs = life.last_obs if life.end == TERMINATED or not alive else self._observe(life, res, positions)
                out.append((ACTIVE | life.end, float(reward), obs, life.last_mask, None))
                self.lives[k] = None
                self._freed.add(k)
                if self.control == "agents":
                    try:  # hand the vehicle back to SUMO's driver (a teleporting one too)
                        libsumo.vehicle.setSpeed(life.vid, -1.0)
                        libsumo.vehicle.setSpeedMode(life.vid, 31)
                    except libsumo.TraCIException:
                        pass
            else:
                obs = self._observe(life, res, positions)
                life.last_obs = obs
                life.last_mask = self.mask(life)
                out.append((ACTIVE, float(reward), obs, life.last_mask, None))
        return out

    def start_step(self):
        """Called before an env step's SUMO steps: slots freed in the last one are free again."""
        self._joined = []
        self._freed = set()

    def reward_terms(self):
        """Per slot: [(term, value)] of the last interval (a life that ended in it keeps its
        slot's terms until the next interval; empty for a slot never used)."""
        return list(self._shown)

    # -- observations --------------------------------------------------------------------------

    @staticmethod
    def _best_offset(vid):
        try:
            for lane in libsumo.vehicle.getBestLanes(vid):
                if lane[0] == libsumo.vehicle.getLaneID(vid):
                    return int(lane[3])
        except libsumo.TraCIException:
            pass
        return 0

    @staticmethod
    def _positions(res):
        """Every vehicle's (x, y, heading rad, speed) now, as arrays with the ids."""
        ids = [v for v, r in res.items() if r[1]]
        get_pos, get_angle = libsumo.vehicle.getPosition, libsumo.vehicle.getAngle
        xy = np.zeros((len(ids), 2))
        heading = np.zeros(len(ids))
        speed = np.zeros(len(ids))
        keep = np.ones(len(ids), dtype=bool)
        for i, v in enumerate(ids):
            try:
                xy[i] = get_pos(v)
                heading[i] = math.radians(90.0 - get_angle(v))
            except libsumo.TraCIException:  # removed in this step (a collision)
                keep[i] = False
            speed[i] = res[v][0]
        if not keep.all():
            ids = [v for v, k in zip(ids, keep) if k]
            xy, heading, speed = xy[keep], heading[keep], speed[keep]
        return ids, xy, heading, speed

    def _observe(self, life, res, positions):
        vid = life.vid
        D = self.distance
        parts = []
        try:
            speed = res[vid][0] if vid in res else libsumo.vehicle.getSpeed(vid)
            lane_id = libsumo.vehicle.getLaneID(vid)
        except libsumo.TraCIException:
            lane_id = ""
        if not lane_id:  # gone, or off the road for a moment (teleporting): as last seen
            return life.last_obs if life.last_obs is not None else np.zeros(self.obs_width, dtype=np.float32)
        internal = lane_id.startswith(":")
        allowed = max(1.0, libsumo.vehicle.getAllowedSpeed(vid))
        for t in self.obs_terms:
            if t == "speed":
                parts.append([min(2.0, speed / allowed)])
            elif t == "acceleration":
                parts.append([min(3.0, max(-3.0, libsumo.vehicle.getAcceleration(vid) / self.max_accel))])
            elif t == "lane":
                idx = libsumo.vehicle.getLaneIndex(vid)
                n = libsumo.edge.getLaneNumber(libsumo.vehicle.getRoadID(vid)) if not internal else 1
                parts.append([idx / max(1, n - 1) if n > 1 else 0.0, 1.0 if internal else 0.0,
                              min(1.0, max(-1.0, self._best_offset(vid) / 2.0))])
            elif t == "route":
                done = libsumo.vehicle.getDistance(vid)
                parts.append([min(1.0, max(0.0, done / life.route_length)),
                              min(1.0, max(0.0, (life.route_length - done) / 1000.0))])
            elif t == "junction":
                if internal:
                    d = 0.0
                else:
                    d = libsumo.lane.getLength(lane_id) - libsumo.vehicle.getLanePosition(vid)
                parts.append([min(1.0, max(0.0, d / D)), 1.0 if internal else 0.0])
            elif t == "conflicts":
                parts.append(self._conflicts(vid, speed, allowed, res))
            elif t == "signal":
                nxt = libsumo.vehicle.getNextTLS(vid)
                if nxt and nxt[0][2] <= D:
                    state = nxt[0][3]
                    parts.append([1.0, nxt[0][2] / D, 1.0 if state in "rRs" else 0.0, 1.0 if state in "yYu" else 0.0,
                                  1.0 if state in "gG" else 0.0])
                else:
                    parts.append([0.0] * 5)
            elif t == "neighbours":
                parts.append(self._neighbours(vid, speed, positions))
        vec = np.concatenate([np.asarray(p, dtype=np.float64).ravel() for p in parts])
        return vec.astype(np.float32)

    def _conflicts(self, vid, speed, allowed, res):
        """The conflict points with foe vehicles that matter most: those this vehicle must yield
        to first, then by the foe's time to reach the conflict point (a stopped foe last), from
        SUMO's junction foes (getJunctionFoes: ego and foe distances to the conflict point, who
        must respond to whom)."""
        D = self.distance
        rows = []
        for f in self._junction_foes(vid, res):
            foe_speed = res[f[0]][0] if f[0] in res else 0.0
            foe_time = f[2] / foe_speed if foe_speed > HALTING_SPEED and f[2] > 0 else math.inf
            ego_time = f[1] / speed if speed > HALTING_SPEED and f[1] > 0 else math.inf
            must_yield = bool(f[7])
            rows.append((not must_yield, foe_time, f, foe_speed, ego_time, foe_time))
        rows.sort(key=lambda r: (r[0], r[1]))
        block = np.zeros((self.n_conflicts, _CONFLICT_WIDTH))
        for i, (_, _, f, foe_speed, ego_time, foe_time) in enumerate(rows[:self.n_conflicts]):
            block[i] = [1.0, min(1.0, max(-1.0, f[1] / D)), min(1.0, max(-1.0, f[2] / D)), 1.0 if f[7] else 0.0,
                        min(1.0, foe_speed / allowed), min(1.0, ego_time / TIME_SCALE),
                        min(1.0, foe_time / TIME_SCALE)]
        return block.ravel()

    def _neighbours(self, vid, speed, positions):
        ids, xy, heading, speeds = positions
        K, R = self.n_neighbours, self.radius
        block = np.zeros((K, _NEIGHBOUR_WIDTH))
        try:
            i = ids.index(vid)
        except ValueError:
            return block.ravel()
        d = xy - xy[i]
        dist = np.hypot(d[:, 0], d[:, 1])
        dist[i] = np.inf
        near = [j for j in np.argsort(dist)[:K] if dist[j] <= R]
        c, s = math.cos(heading[i]), math.sin(heading[i])
        vx0, vy0 = speed * c, speed * s
        for row, j in enumerate(near):
            dx, dy = d[j]
            vx = speeds[j] * math.cos(heading[j]) - vx0
            vy = speeds[j] * math.sin(heading[j]) - vy0
            dh = heading[j] - heading[i]
            block[row] = [1.0, (c * dx + s * dy) / R, (-s * dx + c * dy) / R,
                          max(-2.0, min(2.0, (c * vx + s * vy) / 15.0)), max(-2.0, min(2.0, (-s * vx + c * vy) / 15.0)),
                          math.cos(dh), math.sin(dh)]
        return block.ravel()

    # -- metrics -------------------------------------------------------------------------------

    def box_only_collisions(self):
        """Collisions the box check found that SUMO never reported (both counted once)."""
        return len(self._pairs - self._sumo_pairs)

    def metrics(self, window_time_loss):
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
        if self.shield:
            m["shield_steps"] = float(self.shield_steps)
        for t in self.weights:
            m[f"reward_vehicle_{t}"] = float(np.mean([l.sums.get(t, 0.0) for l in lives])) if lives else nan
        return m
