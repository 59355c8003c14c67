"""SUMO traffic signals and vehicles as macrpo agents: the adapter the env workers host
(libsumo), made of the parts below.

The env worker runs this module as `macrpo_sumo`, after the modules it is made of (each a
top-level module, each importing only those before it; `ADAPTER.modules` in
adapters/sumo/src/kind.rs ships them in this order):
- macrpo_sumo_common: SUMO's install and tools, libsumo's messages, temp dirs, XML, units;
- macrpo_sumo_network: the road network and SUMO's command line;
- macrpo_sumo_demand: route files, flows, random trips, the episode's parameters;
- macrpo_sumo_signals: the signals' programs, masks, yellow and all-red, the baselines' choice;
- macrpo_sumo_lanes: what the signals read of their lanes after a step;
- macrpo_sumo_observations, macrpo_sumo_rewards: the signals' terms, one function each;
- macrpo_sumo_metrics: vehicles' trips, the step's counts, the episode metrics;
- macrpo_sumo_shield, macrpo_sumo_collisions, macrpo_sumo_vehicle_observations,
  macrpo_sumo_vehicles: the learning vehicles (their shield, box check, observation terms,
  slots, actions, rewards and metrics).
It builds one `SumoAdapter(cfg)` per process (libsumo runs one simulation per process) from the
resolved `[env.sumo]` (every default written out by the trainer, which checked every range;
the adapter checks what only SUMO can tell) and calls `spec`, `reset`, `step`, `scene` and
`close` (macrpo_adapter.Adapter).

Agents: the learning signals first (sorted by id), then the vehicle slots `vehicle_<k>` of
`[env.sumo.vehicles]` (see macrpo_sumo_vehicles). An env step is one signal decision interval,
or with learning vehicles one vehicle action interval, the signals then deciding every
`decision_interval / action_interval`-th step (their mask allows only the green they show or
go to in between).

Time lines:
- the *simulation clock* is SUMO's time (s), starting at the run's begin time (0 unless a
  sumocfg or `--begin` says otherwise);
- *agent time* (s) starts after the warm-up: agent time 0 = begin + `simulation.warmup`; the
  episode is truncated when agent time reaches `simulation.horizon`;
- flow `begin`/`end` are on the simulation clock (they include the warm-up).

Choices made here where SUMO leaves the behaviour open (the other parts say theirs):
- Hook state `time_s` is agent time (plus `sim_time_s`, the clock); the reset hook's
  `time_s` is the clock after the warm-up (plus `warmup_s`).
- 64-bit seeds: SUMO's --seed is a signed 32-bit option, so the low 32 bits are passed in
  two's complement; reset(None) draws SUMO's seed from the adapter's RNG.
"""

from __future__ import annotations

import atexit
import math
import os
import shutil
from collections.abc import Callable, Sequence
from typing import Any

import libsumo
import numpy as np

from macrpo_adapter import (
    ACTIVE,
    EMPTY,
    TERMINATED,
    TRUNCATED,
    Actions,
    Agent,
    ConfigError,
    Observation,
    Space,
    Spec,
    Step,
    discrete,
    load_hook,
)
from macrpo_sumo_common import (
    HALTING_SPEED,
    SPEED,
    Config,
    Stderr,
    fmt,
    freeze,
    make_temp_dir,
    steps_of,
    sumo_message,
    sumo_seed,
    user_options,
)
from macrpo_sumo_demand import Demand, departures
from macrpo_sumo_lanes import JUNCTION_EVENTS, WAIT, LaneCounter, LaneStats
from macrpo_sumo_metrics import Traffic
from macrpo_sumo_network import Network, simulation_options
from macrpo_sumo_observations import SignalObserver
from macrpo_sumo_rewards import SignalRewarder
from macrpo_sumo_signals import (
    LaneIndex,
    Layout,
    SignalSettings,
    check_actions,
    follow_program,
    link_points,
    mask,
    max_pressure_choice,
    max_wave_choice,
    read_signals,
    start_episode,
    transition,
)
from macrpo_sumo_vehicles import Vehicles

#: Colours of a signal's link states in recordings.
_STATE_COLOURS = {"G": [0.0, 0.9, 0.0, 1.0], "g": [0.0, 0.55, 0.0, 1.0], "y": [1.0, 0.8, 0.0, 1.0],
                  "Y": [1.0, 0.8, 0.0, 1.0], "u": [1.0, 0.5, 0.0, 1.0], "r": [0.9, 0.0, 0.0, 1.0],
                  "s": [0.6, 0.0, 0.3, 1.0], "o": [0.5, 0.5, 0.5, 1.0], "O": [0.7, 0.7, 0.7, 1.0]}


class SumoAdapter:
    """One SUMO simulation (libsumo) whose traffic lights and vehicles are the agents; see the
    module doc.

    `active`: the agent ids now acting. `sumo_step_listener`: None, or a callable(adapter)
    called after every SUMO step of agent time (instrumentation for tests; it may read libsumo).
    """

    def __init__(self, cfg: Config) -> None:
        self._tmp: str | None = make_temp_dir()
        self._started = False
        self._episode_open = False
        self._t0: float | None = None
        self.active: list[str] = []
        self.sumo_step_listener: Callable[[SumoAdapter], None] | None = None
        # The worker may exit without close() (the trainer closed the pipe): still end SUMO
        # (it writes its outputs) and remove the temp dir.
        atexit.register(self.close)
        try:
            self._setup(cfg, self._tmp)
        except BaseException:
            self.close()
            raise

    # -- construction ------------------------------------------------------------------------

    def _setup(self, cfg: Config, tmp: str) -> None:
        self.name = str(cfg["name"] or "sumo")
        sim = self._sim = cfg["simulation"]
        self.step_length = float(sim["step_length"])
        self.warmup = float(sim["warmup"])
        self.horizon = float(sim["horizon"])
        # The options the adapter sets itself are refused in sumo_args by the Rust config.
        self._begin: float | None = None if sim.get("begin") is None else float(sim["begin"])
        self._warmup_steps = steps_of(self.warmup, self.step_length)
        self._gridlock_after = float(sim["gridlock_after"])
        log_dir = os.environ.get("MACRPO_LOG_DIR")
        self._warnings_log: str | None = (os.path.join(log_dir, f"sumo-{os.getpid()}.log")
                                          if log_dir and sim["warnings"] == "log" else None)
        """The run directory's log SUMO's warnings go to (`simulation.warnings = "log"`), or None."""
        self._loads = self._kept = 0
        """Loads that wrote a warnings file, and those whose file is in the log."""
        self._gridlock_at: float | None = None
        """Agent time (s) at which a gridlock ended the episode, else None."""
        self._veh = Vehicles(cfg["vehicles"], self.step_length) if cfg["vehicles"]["max_agents"] > 0 else None
        sig = cfg["signals"]
        self.settings = SignalSettings.of(sig, self.step_length)
        self._gridlock_penalty = float(sig["gridlock_penalty"])
        # An env step is one signal decision, or with learning vehicles one vehicle action interval.
        step_s = self.settings.decision_interval if self._veh is None else self._veh.action_interval
        self._episode_decisions = steps_of(self.horizon, step_s)
        self.demand = Demand(cfg["demand"], cfg["parameters"])
        hooks = cfg["hooks"]
        self._hook_reward = load_hook(hooks["reward"], "hooks.reward") if hooks["reward"] else None
        self._hook_obs = load_hook(hooks["observation"], "hooks.observation") if hooks["observation"] else None
        self._hook_reset = load_hook(hooks["reset"], "hooks.reset") if hooks["reset"] else None
        hook_width = int(hooks["observation_width"]) if self._hook_obs is not None else 0
        if libsumo.isLoaded():
            raise RuntimeError("libsumo already runs a simulation in this process (one per process): "
                               "close the other SumoAdapter first")
        self.net = Network(cfg["network"], tmp)
        self.net.start()
        self._started = True
        self.begin = libsumo.simulation.getTime() if self._begin is None else self._begin
        self.demand.check(self.net)
        self._signals = read_signals(sig, self.settings, self._veh is not None, self.net.field)
        self._signal_ids = [s.id for s in self._signals]
        self._lane_index = LaneIndex(self._signals)
        layout = Layout.of(self._signals, sig["grouping"])
        self._n_actions = layout.n_actions
        self._observer = SignalObserver(sig["observation"], self.settings, layout, hook_width)
        self._rewarder = SignalRewarder(sig["reward"], self._hook_reward is not None)
        needs = self._observer.needs() | self._rewarder.needs()
        if self._hook_reward is not None or self._hook_obs is not None:
            needs.add(WAIT)  # the hooks' state has each lane's waiting time
        self._lane_counter = LaneCounter(self._lane_index, self.settings.approach_distance, needs)
        self._traffic = Traffic(self.step_length, JUNCTION_EVENTS in needs)
        self._setup_timing()
        self._setup_spaces(layout)
        self._setup_scene()
        # Trial load with episode-0 inputs (its own RNG), so bad route files, flows and
        # sumo_args fail here, not at the first reset.
        self._rng = np.random.default_rng(0)
        # The trial load reads every route at once (--route-steps 0: SUMO otherwise reads them
        # 200 s ahead, and a bad vehicle late in a file would fail in the middle of training).
        self._load_episode(np.random.default_rng(0), 0, extra=["--route-steps", "0"])
        # The run's begin time (s): simulation.begin, else the sumocfg's.
        self.begin = libsumo.simulation.getTime()
        self._notes = self._check_window()

    def _check_window(self) -> list[str]:
        """The simulated window and the vehicles departing in it (the first episode's demand,
        before `demand.scale`), as notes for `macrpo scenario check`; a window in which no
        vehicle departs is a config error, unless a reset hook may add them."""
        t0, t_act = self.begin, self.begin + self.warmup
        t1 = t_act + self.horizon
        routes = self._episode_routes
        warm, acting = departures(routes, t0, t_act), departures(routes, t_act, t1)
        begin_from = ("simulation.begin" if self._begin is not None
                      else "the .sumocfg's begin" if self.net.sumocfg else "SUMO's default 0")
        if warm.vehicles + acting.vehicles <= 0.0:
            span = (f"the demand's departures lie in {acting.first:g}-{acting.last:g} s"
                    if acting.first is not None and acting.last is not None else "the demand has no departures")
            if self._hook_reset is not None:
                # The reset hook may put the vehicles on the road itself.
                return [f"simulated window: {t0:g}-{t1:g} s of SUMO's clock (begin from {begin_from})",
                        f"departures in it: none from the demand ({span}); hooks.reset may add vehicles"]
            raise ConfigError("simulation.begin",
                              f"no vehicle departs in the simulated window {t0:g}-{t1:g} s of SUMO's clock "
                              f"(begin {t0:g} s from {begin_from}, simulation.warmup {self.warmup:g} s, "
                              f"simulation.horizon {self.horizon:g} s), and {span}: set simulation.begin (or "
                              "the .sumocfg's begin) and simulation.horizon to cover them")
        notes = [f"simulated window: {t0:g}-{t1:g} s of SUMO's clock (begin from {begin_from}; "
                 f"{self.warmup:g} s of warm-up, then {self.horizon:g} s of decisions)",
                 f"departures in it: about {round(warm.vehicles + acting.vehicles)} vehicles "
                 f"({round(warm.vehicles)} in the warm-up, {round(acting.vehicles)} while the agents act"
                 + (", before demand.scale" if self.demand.scale != 1.0 else "") + ")"]
        return notes

    def _setup_timing(self) -> None:
        """SUMO steps per env step: one signal decision, or with learning vehicles one vehicle
        action interval; signals then decide every `_per_decision`-th env step (between, their
        mask allows only the green they show or go to)."""
        self._per_decision = 1
        if self._veh is None:
            self._env_sub = self.settings.n_sub
            return
        self._env_sub = self._veh.n_sub
        if self._signals:
            self._per_decision = max(1, steps_of(self.settings.decision_interval, self._veh.action_interval))

    def _setup_spaces(self, layout: Layout) -> None:
        self._obs_spaces: list[Space] = self._observer.spaces(self._signals)
        self._act_spaces: list[Space] = [discrete(n) for n in self._n_actions]
        self._groups = list(layout.groups)
        self._n_signals = len(self._signals)
        self.agents = list(self._signal_ids)
        if self._veh is not None:
            # Vehicle slots follow the signals: one group `vehicles`.
            obs, act = self._veh.spaces()
            self.agents += self._veh.slots
            self._obs_spaces += obs
            self._act_spaces += act
            self._groups += ["vehicles"] * len(self._veh.slots)

    def _setup_scene(self) -> None:
        """The static geometry recordings draw: lanes, and where each signal's lights are."""
        self._scene_lanes = []
        for l in libsumo.lane.getIDList():
            shape = libsumo.lane.getShape(l)
            if len(shape) >= 2:
                self._scene_lanes.append((l, [[float(x), float(y), 0.0] for x, y in shape],
                                          float(libsumo.lane.getWidth(l))))
        self._scene_links = [link_points(s) for s in self._signals]

    # -- episodes ----------------------------------------------------------------------------

    def spec(self) -> Spec:
        """The agents, their spaces and groups."""
        return {"name": self.name, "agents": list(self.agents), "observation_spaces": self._obs_spaces,
                "action_spaces": self._act_spaces, "groups": list(self._groups),
                # Vehicles come and go: steps with no vehicle on the road belong to the episode.
                "idle_steps": self._veh is not None, "notes": list(self._notes)}

    def _episode_args(self, seed: int, params: dict[str, float], rt_seed: int) -> list[str]:
        """SUMO's load arguments of one episode (writes its demand files into the temp dir)."""
        assert self._tmp is not None
        horizon_end = self.begin + self.warmup + self.horizon
        routes = self.demand.files(self.net, self._tmp, params, rt_seed, self.begin, horizon_end)
        user = list(self._sim["sumo_args"])
        have = user_options(user)
        # The window is the scenario's: SUMO starts at its begin and runs one step past its end
        # (a .sumocfg's own begin and end do not cut it short).
        window = [("--begin", fmt(self._begin))] if self._begin is not None else []
        window.append(("--end", fmt(horizon_end + self.step_length)))
        opts = [("--seed", str(seed)), *window,
                *simulation_options(self._sim, self.step_length, self.warmup + self.horizon, self._veh is not None)]
        if self._warnings_log is not None:
            # SUMO writes this episode's warnings to a file of its own in the temp dir (none to
            # the terminal), closed by the next load: appended to the run directory's log then,
            # and at close.
            self._loads += 1
            opts.append(("--error-log", os.path.join(self._tmp, f"sumo-warnings-{self._loads}.log")))
            if ("--no-warnings", "true") not in opts:
                opts.append(("--no-warnings", "true"))
        scale = self.demand.scale_of(params)
        if scale != 1.0:
            opts.append(("--scale", repr(scale)))
        self._episode_routes = routes
        args = self.net.base_args()
        if routes:
            args += ["--route-files", ",".join(routes)]
        for k, v in opts:
            if k not in have:
                args += [k, v]
        return args + user

    def _load_episode(self, rng: np.random.Generator, seed_for_sumo: int,
                      extra: Sequence[str] = ()) -> dict[str, float]:
        """Loads an episode with parameters drawn from `rng`; returns them."""
        params, rt_seed = self.demand.draw(rng)
        args = self._episode_args(seed_for_sumo, params, rt_seed) + list(extra)
        self._last_args = args
        exc: Exception | None = None
        with Stderr() as err:
            try:
                libsumo.simulation.load(args)
            except Exception as e:  # noqa: BLE001 - reported with SUMO's own message
                exc = e
        if exc is not None:
            msg = sumo_message(err.text, exc)
            field = self.demand.blame(msg) or "simulation.sumo_args"
            net = self.net
            if field.startswith("demand."):
                pass
            elif "flows.rou.xml" in msg:
                field = "demand.flows"
            elif "random.trips.xml" in msg:
                field = "demand.random_trips"
            elif net.sumocfg and (net.sumocfg in msg or any(os.path.basename(p) in msg for p in net.cfg_routes)):
                field = "network.sumocfg"
            net.restart()
            raise ConfigError(field, f"SUMO cannot load the episode: {msg}")
        self._keep_warnings(but_last=True)
        return params

    def reset(self, seed: int | None = None) -> Step:
        """Loads a new episode, runs the warm-up, takes over the signals. seed: 64-bit int, or
        None (continue with the adapter's RNG)."""
        self._episode_open = False  # until this reset succeeds
        self.active = []
        if seed is not None:
            self._rng = np.random.default_rng(int(seed) & 0xFFFFFFFFFFFFFFFF)
            seed_for_sumo = sumo_seed(seed)
        else:
            seed_for_sumo = int(self._rng.integers(0, 2**31))
        params = self._load_episode(self._rng, seed_for_sumo)
        self._episode_seed = seed_for_sumo
        self._episode_params = params
        dt = self.step_length
        if self._warmup_steps:
            libsumo.simulationStep(self.begin + self._warmup_steps * dt)
        self._t0 = self.begin + self._warmup_steps * dt     # simulation clock (s) of agent time 0
        self._t_end = self._t0 + self.horizon
        self._now = libsumo.simulation.getTime()
        self._decisions = 0
        self._gridlock_at = None
        self._traffic.reset(self._t0, self._t_end)
        self._lane_counter.reset()
        for s in self._signals:
            start_episode(s, self.settings, self._now)
        if self._hook_reset is not None:
            self._hook_reset(libsumo, {"seed": seed_for_sumo, "parameters": dict(params), "time_s": self._now,
                                       "warmup_s": self.warmup})
            self._traffic.track_new()  # the hook may have added, moved or removed vehicles
        lanes = self._lane_stats()
        for s, w in zip(self._signals, lanes.wait_per_signal, strict=True):
            s.prev_wait = w
        obs = self._observations(lanes)
        self.active = list(self._signal_ids)
        self._episode_open = True
        out = []
        for a, s in enumerate(self._signals):
            s.mask = mask(s, self._n_actions[a], self.settings)
            out.append(Agent(ACTIVE, 0.0, obs[a], s.mask.copy()))
        if self._veh is not None:
            # No vehicle is an agent at the start: they join as they depart.
            self._veh.reset(seed_for_sumo, self._traffic.vinfo)
            out += [EMPTY] * len(self._veh.slots)
        return Step(out, {})

    def _sumo_step(self, last: bool) -> None:
        """One SUMO step of agent time with the per-step bookkeeping (departures, arrivals,
        teleports, collisions, halting, emergency braking, junction throughput). `last`: the
        env step's last, after which observations and rewards read the vehicles' lanes (the
        learning vehicles and a step listener read them every step)."""
        veh, traffic = self._veh, self._traffic
        if veh is not None:
            veh.before_sumo_step(traffic.res)
        libsumo.simulationStep()
        self._now = now = libsumo.simulation.getTime()
        departed = traffic.departures()
        if veh is not None:
            for v in departed:
                veh.departed(v, now)
        with_lanes = last or veh is not None or self.sumo_step_listener is not None
        ev = traffic.count_step(now, self._signals, self._lane_index.owner, with_lanes)
        if veh is not None:
            veh.after_sumo_step(ev.prev, ev.res, ev.arrived, ev.teleported, ev.collisions)
        if self.sumo_step_listener is not None:
            self.sumo_step_listener(self)

    def _lane_stats(self) -> LaneStats:
        return self._lane_counter.stats(self._now, self._traffic.res, self._signals)

    def _hook_state(self, lanes: LaneStats) -> Any:
        """The read-only state the reward and observation hooks receive."""
        assert self._t0 is not None
        index = self._lane_index
        sigs = {}
        for s in self._signals:
            sigs[s.id] = {"green_phase": s.current, "time_in_green_s": s.time_in_green,
                          "lanes": {l: {"vehicles": int(lanes.count[i]), "halting": int(lanes.halting[i]),
                                        "waiting_time_s": float(lanes.wait[i]),
                                        "mean_speed_m_s": float(libsumo.lane.getLastStepMeanSpeed(l)),
                                        "length_m": float(index.length[i])}
                                    for l, i in zip(s.lanes_in, s.in_idx, strict=True)}}
        return freeze({"time_s": self._now - self._t0, "sim_time_s": self._now, "signals": sigs})

    def _observations(self, lanes: LaneStats, state: Any = None) -> list[Observation]:
        hook_obs = None
        if self._hook_obs is not None:
            state = state if state is not None else self._hook_state(lanes)
            hook_obs = self._hook_obs(state)
        return self._observer.observe(self._signals, lanes, hook_obs)

    def step(self, actions: Actions) -> Step:
        """One env step: one signal decision interval, or with learning vehicles one vehicle
        action interval (signals then decide every `_per_decision`-th step). actions: one number
        per agent (stride 1): a signal's green index, a vehicle's action. The episode's metrics
        come (and `ended` is true) only in the step that ends it (the horizon)."""
        if not self._episode_open:
            raise RuntimeError("step without a running episode: call reset first")
        a64 = np.asarray(actions, dtype=np.float64).ravel()
        if a64.size != len(self.agents):
            raise ValueError(f"{a64.size} action numbers for {len(self.agents)} agents of stride 1")
        settings = self.settings
        chosen = check_actions(self._signals, self._n_actions, a64, settings.control == "agents")
        veh = self._veh
        if veh is not None:
            veh.start_step()
            veh.apply(a64, self._n_signals, 1)
            # No vehicle joins in the episode's last step: a life must act before it ends.
            veh.last_step = self._decisions + 1 >= self._episode_decisions
        control = settings.control
        if self._decisions % self._per_decision == 0:
            if control == "max-pressure":
                vehicles = self._lane_stats().count
                chosen = [max_pressure_choice(s, vehicles) for s in self._signals]
            elif control == "max-wave":
                queues = self._lane_stats().halting
                chosen = [max_wave_choice(s, queues) for s in self._signals]
            for a, s in enumerate(self._signals):
                # The decision interval's states, shown env step by env step.
                s.plan = None if settings.program_runs else transition(s, chosen[a], settings.n_sub)
                s.plan_at = 0
        for s in self._signals:
            s.throughput = 0
            s.emergency = set()
        dt = self.step_length
        n_env = self._env_sub
        for k in range(n_env):
            for s in self._signals:
                if s.plan is not None:
                    st = s.plan[0][s.plan_at + k]
                    if st != s.shown:
                        libsumo.trafficlight.setRedYellowGreenState(s.id, st)
                        s.shown = st
            self._sumo_step(k == n_env - 1)
        for s in self._signals:
            if s.plan is None:
                follow_program(s)
            else:
                # Steps of this env step that showed the green the plan leads to.
                green_from = settings.n_sub - s.plan[1]
                shown_green = sum(1 for i in range(s.plan_at, s.plan_at + n_env) if i >= green_from)
                s.time_in_green += shown_green * dt
                s.plan_at += n_env
        self._decisions += 1
        next_decides = self._decisions % self._per_decision == 0
        lanes = self._lane_stats()
        state = None
        if self._hook_reward is not None or self._hook_obs is not None:
            state = self._hook_state(lanes)
        hook_rewards = self._hook_reward(state) if self._hook_reward is not None else None
        rewards = self._rewarder.rewards(self._signals, lanes, hook_rewards)
        obs = self._observations(lanes, state)
        done = self._decisions >= self._episode_decisions
        flags = ACTIVE | (TRUNCATED if done else 0)
        if not done and self._gridlock_after > 0.0 and self._traffic.standing_still(self._gridlock_after):
            # A gridlock ends the episode: the signals' last reward is the penalty's (the rest
            # of a jammed episode would be at least as bad), their episode terminated.
            self._gridlock_at = self._now - self._t0
            done = True
            flags = ACTIVE | TERMINATED
            rewards = [r + self._gridlock_penalty for r in rewards]
        out = []
        for a, s in enumerate(self._signals):
            s.mask = mask(s, self._n_actions[a], settings, next_decides)
            out.append(Agent(flags, rewards[a], obs[a], s.mask.copy()))
        self.active = list(self._signal_ids)
        if veh is not None:
            out += veh.finish(self._traffic.res, done)
            self.active += [veh.slots[k] for k, life in enumerate(veh.lives) if life is not None]
        metrics: dict[str, float] = {}
        if done:
            metrics = self._episode_metrics()
            self.active = []
            self._episode_open = False
        return Step(out, metrics, done)

    def _episode_metrics(self) -> dict[str, float]:
        """The episode's traffic metrics (macrpo_sumo_metrics), the mean over the signals of each
        reward term's sum, and the learning vehicles' metrics."""
        veh = self._veh
        m, time_loss = self._traffic.episode_metrics(self._now, self.horizon,
                                                     veh.box_only_collisions() if veh is not None else 0)
        if self._signals:
            for t in self._rewarder.names():
                m[f"reward_{t}"] = float(np.mean([s.sums.get(t, 0.0) for s in self._signals]))
            m["reward_gridlock"] = self._gridlock_penalty if self._gridlock_at is not None else 0.0
        m["gridlock"] = 1.0 if self._gridlock_at is not None else 0.0
        m["gridlock_at_s"] = self._gridlock_at if self._gridlock_at is not None else self.horizon
        if veh is not None:
            m.update(veh.metrics(time_loss))
        return m

    # -- recordings --------------------------------------------------------------------------

    def scene(self) -> dict[str, Any] | None:
        """The current state for recordings (positions in network metres, yaw in radians about z
        from +x), or None before the first reset."""
        if self._t0 is None:
            return None
        objects: list[dict[str, Any]] = []
        for lane, pts, width in self._scene_lanes:
            internal = lane.startswith(":")
            objects.append({"id": f"lane/{lane}",
                            "shape": {"Line": {"points": pts, "thickness": width * (0.6 if internal else 0.9),
                                               "closed": False}},
                            "position": [0.0, 0.0, 0.0], "yaw": 0.0,
                            "color": [0.45, 0.45, 0.45, 0.6] if internal else [0.3, 0.3, 0.3, 1.0], "label": None})
        for s, link_pts in zip(self._signals, self._scene_links, strict=True):
            state = libsumo.trafficlight.getRedYellowGreenState(s.id)
            for i, p in enumerate(link_pts):
                if p is None or i >= len(state):
                    continue
                objects.append({"id": f"tls/{s.id}/{i}", "shape": {"Sphere": {"radius": 0.7}}, "position": p,
                                "yaw": 0.0, "color": _STATE_COLOURS.get(state[i], [1, 1, 1, 1]),
                                "label": s.id if i == 0 else None})
        veh = self._veh
        learning = veh.by_vid if veh is not None else {}
        for v, r in self._traffic.res.items():
            try:
                x, y = libsumo.vehicle.getPosition(v)
                angle = libsumo.vehicle.getAngle(v)
            except libsumo.TraCIException:
                continue
            info = self._traffic.vinfo.get(v) or (4.5, 13.9, 5.0, 1.8, 1.5)
            length, width, height = info[2], info[3], info[4]
            yaw = math.radians(90.0 - angle)
            cx, cy = x - math.cos(yaw) * length / 2, y - math.sin(yaw) * length / 2
            halting = r[SPEED] < HALTING_SPEED
            life = learning.get(v)
            if life is not None:  # a learning vehicle: green (darker when halting), its slot as label
                color = [0.0, 0.5, 0.1, 1.0] if halting else [0.1, 0.85, 0.2, 1.0]
            else:  # human-driven: blue, red when halting
                color = [0.9, 0.1, 0.1, 1.0] if halting else [0.2, 0.45, 0.95, 1.0]
            objects.append({"id": f"veh/{v}", "shape": {"Box": {"length": length, "width": width, "height": height}},
                            "position": [cx, cy, height / 2], "yaw": yaw, "color": color,
                            "label": None if life is None or veh is None else veh.slots[life.slot]})
        terms = [[[t, float(v)] for t, v in s.terms] for s in self._signals]
        if veh is not None:
            terms += [[[t, float(v)] for t, v in slot_terms] for slot_terms in veh.reward_terms()]
        return {"time_s": float(self._now - self._t0), "objects": objects, "reward_terms": terms}

    def _keep_warnings(self, but_last: bool = False) -> None:
        """Appends the warnings of the loads SUMO has closed (`but_last`: all but the newest,
        still open) to the run directory's log, in order, and removes their files."""
        if self._warnings_log is None or self._tmp is None:
            return
        for n in range(self._kept + 1, self._loads + (0 if but_last else 1)):
            path = os.path.join(self._tmp, f"sumo-warnings-{n}.log")
            if os.path.exists(path):
                if os.path.getsize(path) > 0:
                    with open(path, encoding="utf-8", errors="replace") as src, \
                            open(self._warnings_log, "a", encoding="utf-8") as dst:
                        shutil.copyfileobj(src, dst)
                os.remove(path)
            self._kept = n

    def close(self) -> None:
        """Ends the simulation (SUMO writes its outputs), keeps its last warnings and removes
        the temp files."""
        atexit.unregister(self.close)
        if self._started:
            try:
                libsumo.close()
            except Exception:  # noqa: BLE001 - closing twice or after a failed load
                pass
            self._started = False
        self._keep_warnings()
        self.active = []
        self._episode_open = False
        tmp = self._tmp
        if tmp and os.path.isdir(tmp):
            shutil.rmtree(tmp, ignore_errors=True)
            self._tmp = None
