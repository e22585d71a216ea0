"""The communication part of a scenario: the trigger policy and the links (delay models,
loss, the delayed protocol's tau_bar). Every error names the file, key, value and what was
expected (`ConfigError`)."""
from __future__ import annotations

from cpf_coordination.config import Section
from cpf_coordination.delay_protocol import DelayProtocol
from cpf_coordination.graph import Graph
from cpf_coordination.links import (
    ConstantDelay,
    DelayModel,
    LinkModel,
    NoDelay,
    SinusoidDelay,
    UniformDelay,
)
from cpf_coordination.triggers import (
    POLICIES,
    DecayingThreshold,
    EveryStep,
    FixedThreshold,
    Periodic,
    RelativeThreshold,
    TriggerPolicy,
)

__all__ = ["policy_config", "trigger_policy", "links_config"]


def policy_config(s: Section, eps: float) -> dict:
    """communication.trigger: the policy and its parameters (docs/coordination.md); defaults
    are relative to the fixed policy's eps = 1/sqrt(c)."""
    name = s.choice("policy", POLICIES, "fixed")
    if name == "decaying":
        out = dict(c0=s.number("c0", eps, positive=True), c1=s.number("c1", 1.0, nonnegative=True),
                   alpha=s.number("alpha", 0.05, positive=True))
    elif name == "relative":
        out = dict(beta=s.number("beta", 0.5, nonnegative=True),
                   eps_min=s.number("eps_min", eps, positive=True))
    elif name == "periodic":
        out = dict(period=s.number("period", 1.0, positive=True))
    else:
        out = {}
    s.finish()
    return {"policy": name, **out}


def trigger_policy(policy: dict, c: float, c_dot: float) -> TriggerPolicy:
    params = {k: v for k, v in policy.items() if k != "policy"}
    name = policy["policy"]
    if name == "fixed":
        return FixedThreshold(c, c_dot)
    if name == "decaying":
        return DecayingThreshold(**params, c_dot=c_dot)
    if name == "relative":
        return RelativeThreshold(**params, c_dot=c_dot)
    if name == "periodic":
        return Periodic(**params)
    return EveryStep()


def _delay_model(s: Section) -> DelayModel:
    kind = s.choice("model", ("none", "constant", "uniform", "sinusoid"))
    if kind == "none":
        model: DelayModel = NoDelay()
    elif kind == "constant":
        model = ConstantDelay(s.number("value", nonnegative=True))
    elif kind == "uniform":
        low = s.number("low", nonnegative=True)
        high = s.number("high")
        if high < low:
            raise s.error("high", high, f"a number >= low = {low}")
        model = UniformDelay(low, high)
    else:
        base = s.number("base", nonnegative=True)
        amplitude = s.number("amplitude", 0.0, nonnegative=True)
        if amplitude > base:
            raise s.error("amplitude", amplitude, f"at most base = {base} (delays are >= 0)")
        model = SinusoidDelay(base, amplitude, s.number("period", positive=True),
                              s.number("phase", 0.0))
    s.finish()
    return model


def links_config(section: Section, graph: Graph, names: list[str], dt: float):
    default = _delay_model(section.section("delay", {"model": "none"}))
    delays = {}
    for i, j in graph.edges:
        delays[(i, j)] = delays[(j, i)] = default
    directed = section.section("directed", {})
    for key in list(directed.data):
        parts = key.split("->") if isinstance(key, str) else []
        if len(parts) != 2 or parts[0] not in names or parts[1] not in names:
            raise directed.error(key, directed.data[key], "a direction 'agent->agent'")
        d = (names.index(parts[0]), names.index(parts[1]))
        if d not in delays:
            raise directed.error(key, directed.data[key], "a direction of a link of the graph")
        delays[d] = _delay_model(directed.section(key))
    loss = section.number("loss", 0.0, minimum=0.0, maximum=1.0)
    if loss >= 1.0:
        raise section.error("loss", loss, "a probability below 1")
    links = LinkModel(graph, dt, delays, loss, seed=0)
    delay = None
    if links.has_delay:
        tau_bar = section.number("tau_bar", nonnegative=True)
        # the link that needs the largest tau_bar (first in edge order on a tie) names the bound
        i, j = max(graph.edges, key=lambda e: links.asymmetry_bound(*e))
        need = links.asymmetry_bound(i, j) + dt
        if tau_bar < need - 1e-12:
            raise section.error(
                "tau_bar", tau_bar,
                f">= {need:g}: link {names[i]}-{names[j]} allows delay asymmetry "
                f"{links.asymmetry_bound(i, j):g} s, plus one step dt = {dt:g} s of delay "
                "quantization, so that every echo arrives before the agreed switch")
        delay = DelayProtocol(tau_bar=tau_bar, tau_max=links.tau_max, dt=dt)
    else:
        section.raw("tau_bar", None)
    section.finish()
    return links, delay
