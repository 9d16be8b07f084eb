"""The in-process lock-step harness: a clock the test moves by hand, and the comparison of a GA
run evaluated through the lock-step protocol classes with the plain in-process run."""
import numpy as np


class Clock:
    """A clock the test sets: ``clock.now = 7.0``."""

    def __init__(self, now: float = 0.0):
        self.now = now

    def __call__(self):
        return self.now


def assert_same_generations(ref, graph, generations):
    """Step both GA runs; every generation's record and the final population are equal."""
    for _ in range(generations):
        assert ref.step() == graph.step()
    np.testing.assert_array_equal(ref.population, graph.population)


def leg_answers(out, agents):
    """The agents' answers to one of the server's outs: a leg's own state goes to that leg alone
    (the robot's state is for the trainer and the record, no leg hears it)."""
    if out.kind != "leg_state":
        return []
    h = out.header
    return agents[h["leg"]].on_state(h["episode"], h["step"], h["final"], out.data, h.get("run"),
                                     h["lost"])


def to_server(server, head, data):
    """The server's outs for a leg's action (or notice)."""
    return server.on_action(head["episode"], head["step"], head["leg"], data, head["sender"],
                            head["run"], head.get("waiting", 0))


def to_listeners(agents, head, data):
    """The answers of every other agent to a leg's posted message (one that does not listen to
    that leg ignores it)."""
    out = []
    for a in agents:
        if a.leg != head["leg"]:
            out += a.on_message(head["episode"], head["step"], head["leg"], data, head["sender"],
                                head["run"])
    return out


def route(item, server, agents):
    """Where a leg's output goes: ("server", outs) for an action, ("leg", answers) for a posted
    message, ("", []) for anything else (a Q-table)."""
    kind, head, data = item
    if kind == "action":
        return "server", to_server(server, head, data)
    if kind == "message":
        return "leg", to_listeners(agents, head, data)
    return "", []
