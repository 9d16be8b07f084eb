"""A per-robot, pure-Python reference of one GA evaluation, the way DEAP users write one.

DEAP evaluates one individual at a time: ``toolbox.evaluate(ind)`` runs one robot's episode in
a Python loop and returns its fitness. This module does exactly that, written from the rules in
docs/model.md and independently of the batched numpy code (plain ints and lists; no numpy over
robots), so it serves two purposes:

* the baseline the benchmark (:mod:`gait_trainer.bench`) compares the batched
  :func:`gait_trainer.episode.run_episode` with;
* a second implementation of the model's step rules (:func:`climber_sim.model.transition`),
  the classifier decision (:meth:`leg_agent.classifier.RuleSets.act`, exact and partial
  matching) and the episode loop (fitness with stroke credits, messages, observations), which
  the tests compare with the batched one.

Only the paper's stability rule is implemented here (the geometric one is a lookup table in
:mod:`climber_sim.stability`, with nothing to restate per robot).
"""
from __future__ import annotations

from typing import Sequence

OBS_BITS = 16          # 4 detector bits + three 4-bit neighbour messages
RULE_BITS = 2 * OBS_BITS + 4
N_RULES = 6
NONE, FORWARD, BACKWARD = 0, 1, 2   # piston commands; lift: FORWARD raises, BACKWARD lowers

#: a decoded rule: (care mask, value, specificity, action 0..8)
Rule = tuple[int, int, int, int]


def decode_rules(bits: Sequence[int]) -> list[Rule]:
    """One leg's 216-bit genome as six rules. A symbol is two bits (w, v): w = 1 is ``#``."""
    if len(bits) != N_RULES * RULE_BITS:
        raise ValueError(f"a leg genome has {N_RULES * RULE_BITS} bits, got {len(bits)}")
    rules = []
    for r in range(N_RULES):
        base = r * RULE_BITS
        care = value = spec = 0
        for k in range(OBS_BITS):
            if not bits[base + 2 * k]:
                care |= 1 << k
                value |= bits[base + 2 * k + 1] << k
                spec += 1
        a = base + 2 * OBS_BITS
        lift = bits[a] * 2 + bits[a + 1]
        swing = bits[a + 2] * 2 + bits[a + 3]
        lift = 0 if lift == 3 else lift
        swing = 0 if swing == 3 else swing
        rules.append((care, value, spec, 3 * lift + swing))
    return rules


def choose(rules: list[Rule], obs: int, partial: bool) -> int:
    """The action of the winning rule for observation word ``obs``.

    Exact: among matching rules the most specific wins, ties to the first; none matches: 0.
    Partial: fewest mismatching specified symbols, then most specific, then the first.
    """
    best_action, best_key = 0, None
    for care, value, spec, action in rules:
        miss = bin((obs ^ value) & care).count("1")
        if partial:
            key = (miss, -spec)
        elif miss == 0:
            key = (0, -spec)
        else:
            continue
        if best_key is None or key < best_key:
            best_key, best_action = key, action
    return best_action


def paper_stable_table(legs: int) -> list[bool]:
    """``table[mask]``: is the planted set ``mask`` (bit i = leg i) stable under the paper rule?

    4 legs: a diagonal pair (L1+R2 or R1+L2). 6 and 8 legs: both end legs of one side and a
    middle leg of the other side.
    """
    if legs == 4:
        supports = [(0, 3), (1, 2)]
    elif legs in (6, 8):
        rear_left = legs - 2
        supports = [(0, rear_left, m) for m in range(3, rear_left, 2)]         # left ends
        supports += [(1, rear_left + 1, m) for m in range(2, rear_left, 2)]    # right ends
    else:
        raise ValueError(f"legs must be 4, 6 or 8, got {legs}")
    needs = [sum(1 << i for i in s) for s in supports]
    return [any(mask & need == need for need in needs) for mask in range(1 << legs)]


def neighbour_slots(legs: int) -> list[list[int]]:
    """Per leg, the legs in its message slots (lateral, ahead, behind); -1 where there is none."""
    rows = legs // 2
    out = []
    for i in range(legs):
        row, side = divmod(i, 2)
        out.append([2 * row + 1 - side,
                    2 * (row - 1) + side if row > 0 else -1,
                    2 * (row + 1) + side if row < rows - 1 else -1])
    return out


def evaluate_robot(genome: Sequence[Sequence[int]], *, steps: int = 20, message: str = "action",
                   stroke_credit: str = "any", matching: str = "exact", progress: str = "forward",
                   stability: str = "paper", disabled: Sequence[bool] | None = None,
                   seal_failure: float = 0.0, seal_draws: Sequence[Sequence[float]] | None = None,
                   ) -> tuple[list[int], int, list[int]]:
    """One robot's episode from the paper's start: (per-leg fitness, forward moves, strokes).

    ``genome`` is one bit list per leg. With ``seal_failure > 0``, ``seal_draws[t][i]`` is the
    uniform number that decides whether leg ``i``'s foot seals if lowered in step ``t`` (the
    batched model draws one per robot and leg every step).
    """
    if stability != "paper":
        raise ValueError("the baseline implements only the paper's stability rule")
    legs = len(genome)
    rules = [decode_rules(g) for g in genome]
    table = paper_stable_table(legs)
    slots = neighbour_slots(legs)
    partial = matching == "partial"
    dis = [bool(d) for d in disabled] if disabled is not None else [False] * legs
    lift = list(dis)                       # disabled legs are held up
    swing = [False] * legs
    contact = [not d for d in dis]
    posted = [0] * legs
    moved = 0
    fitness = [0] * legs
    strokes = [0] * legs
    after_power = [True] * legs
    forward = 0
    for t in range(steps):
        # every leg observes and decides
        actions = [0] * legs
        for i in range(legs):
            if dis[i]:
                continue
            obs = (moved > 0) | lift[i] << 1 | swing[i] << 2 | contact[i] << 3
            for k, j in enumerate(slots[i]):
                if j >= 0 and not dis[j]:
                    obs |= posted[j] << (4 + 4 * k)
            actions[i] = choose(rules[i], obs, partial)
        # lift phase
        new_lift, new_contact = list(lift), list(contact)
        for i in range(legs):
            if dis[i]:
                continue
            cmd = actions[i] // 3
            if cmd == FORWARD:
                new_lift[i] = True
            elif cmd == BACKWARD:
                new_lift[i] = False
            if new_lift[i]:
                new_contact[i] = False
            elif lift[i]:  # lowered this step: it seals unless the vacuum fails
                new_contact[i] = not (seal_failure > 0 and seal_draws[t][i] < seal_failure)
        mask = sum(1 << i for i in range(legs) if new_contact[i])
        # swing phase
        to_front = [not dis[i] and actions[i] % 3 == FORWARD and not swing[i]
                    for i in range(legs)]
        to_back = [not dis[i] and actions[i] % 3 == BACKWARD and swing[i] for i in range(legs)]
        pushes = [new_contact[i] and to_back[i] for i in range(legs)]
        pulls = [new_contact[i] and to_front[i] for i in range(legs)]
        ok = table[mask]
        if ok and any(pushes) and any(pulls):
            ok = False      # opposed
        elif ok and any(pushes):
            ok = all(pushes[i] for i in range(legs) if new_contact[i])   # else dragged
        elif ok and any(pulls):
            ok = all(pulls[i] for i in range(legs) if new_contact[i])
        moved = (any(pushes) - any(pulls)) if ok else 0
        # credit
        gain = moved if progress == "net" else int(moved > 0)
        forward += moved > 0
        for i in range(legs):
            power = ok and pushes[i]
            ret = ok and new_lift[i] and to_front[i]
            if stroke_credit == "any":
                paid = power or ret
            else:
                paid_return = ret and after_power[i]
                paid = power or paid_return
                after_power[i] = (after_power[i] and not paid_return) or power
            strokes[i] += paid
            fitness[i] += gain + paid
        if ok:
            for i in range(legs):
                if to_front[i] or to_back[i]:
                    swing[i] = not swing[i]
            lift, contact = new_lift, new_contact
        # what each leg posts for the next step
        for i in range(legs):
            if message == "action":
                lc, sc = divmod(actions[i], 3)
                posted[i] = lc | sc << 2
            else:
                posted[i] = lift[i] | swing[i] << 1 | contact[i] << 2 | dis[i] << 3
    return fitness, forward, strokes


def evaluate_population(population: Sequence[Sequence[Sequence[int]]], sim: object, ep: object,
                        seals: object = None, disabled: Sequence[bool] | None = None,
                        ) -> list[tuple[list[int], int, list[int]]]:
    """Evaluate robots one after another (``population[j]`` is robot j's per-leg bit lists).

    ``sim`` and ``ep`` are a :class:`~climber_sim.model.SimParams` and an
    :class:`~gait_trainer.episode.EpisodeParams`. With a seal failure probability, robot j's
    seal numbers come from the same counter-based source as the batched model's
    (:class:`climber_sim.seeding.SealDraws`: one number per generation, robot, step and leg), so
    both implementations see the same vacuum failures.
    """
    from climber_sim.seeding import counter_uniform
    if sim.veto != "step":
        raise ValueError("the baseline implements only the step veto")
    n_robots = len(population)
    draws: list | None = None
    if sim.seal_failure > 0:
        if seals is None:
            raise ValueError("seal draws are required when seal_failure > 0")
        legs = len(population[0]) if n_robots else 0
        draws = [[counter_uniform(seals.seed, seals.generation, seals.first + j, t,
                                  list(range(legs))).tolist() for t in range(ep.steps)]
                 for j in range(n_robots)]
    kw = dict(steps=ep.steps, message=ep.message, stroke_credit=ep.stroke_credit,
              matching=ep.matching, progress=ep.progress, stability=sim.stability,
              disabled=disabled, seal_failure=sim.seal_failure)
    return [evaluate_robot(robot, seal_draws=draws[j] if draws else None, **kw)
            for j, robot in enumerate(population)]
