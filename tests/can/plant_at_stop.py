"""Where an ideal plant was when ldm-node's stop turned its bridge off, from the plant state the
node's --state-out gives at its exit.

ldm-node writes the plant after its stop: the bridge goes off first (the fault latch), then the tick
thread is told to stop, and a tick thread that is behind (as in user-mode Linux) may run a few more
ticks meanwhile, with duty 0: the coil, at rest on its target a moment before, has started to fall
back toward 0 (one 1 ms tick moves the default plant 4 um at 5 mm). With duty 0 the ideal plant
(m x'' + c x' + k x = 0, ldm-sim's model, host/plant/src/ideal_plant.cpp) moves from rest at x0 as
x0 * phi(t), so the state (x, v) at exit fixes t (the ratio v / x = phi'(t) / phi(t)) and then
x0 = x / phi(t). The free time is searched on whole ticks, 0 .. 50.

Usage: /usr/bin/python3 plant_at_stop.py STATE_JSON [MASS_KG DAMPING_NS_PER_M STIFFNESS_N_PER_M]
  (default: the default plant's, host/plant/src/default_plant.cpp). Prints "X0_M TICKS X_M V_MPS":
  the position when the bridge went off, the ticks it ran free after it, and the state at exit.
As a module: at_stop(state, mass_kg, damping_ns_per_m, stiffness_n_per_m) -> (x0_m, ticks).
"""
import cmath
import json
import sys

# host/plant/src/default_plant.cpp: mass 10 g, w 41.26575965 rad/s, zeta 0.7897546646.
DEFAULT_MASS_KG = 0.010
DEFAULT_STIFFNESS_N_PER_M = DEFAULT_MASS_KG * 41.26575965 ** 2
DEFAULT_DAMPING_NS_PER_M = 2.0 * 0.7897546646 * 41.26575965 * DEFAULT_MASS_KG
MAX_FREE_TICKS = 50


def free_response(t, mass_kg, damping, stiffness):
    """(phi, phi') at t: the free motion of m x'' + c x' + k x = 0 from x = 1, v = 0."""
    s = damping / (2.0 * mass_kg)
    w2 = stiffness / mass_kg
    r = cmath.sqrt(s * s - w2)  # imaginary when underdamped
    if abs(r) < 1e-9:  # critical damping
        e = cmath.exp(-s * t)
        return ((1 + s * t) * e).real, (-w2 * t * e).real
    p1, p2 = -s + r, -s - r  # x = a e^{p1 t} + b e^{p2 t}, a + b = 1, a p1 + b p2 = 0
    a = -p2 / (p1 - p2)
    b = p1 / (p1 - p2)
    e1, e2 = cmath.exp(p1 * t), cmath.exp(p2 * t)
    return (a * e1 + b * e2).real, (a * p1 * e1 + b * p2 * e2).real


def at_stop(state, mass_kg=DEFAULT_MASS_KG, damping=DEFAULT_DAMPING_NS_PER_M,
            stiffness=DEFAULT_STIFFNESS_N_PER_M):
    x = state["plant"]["x_m"]
    v = state["plant"]["v_mps"]
    tick_s = state["tick_us"] * 1e-6
    best = None
    for k in range(MAX_FREE_TICKS + 1):
        phi, dphi = free_response(k * tick_s, mass_kg, damping, stiffness)
        x0 = x / phi
        miss = abs(v - x0 * dphi)  # the velocity this start and free time predict, against v
        if best is None or miss < best[0]:
            best = (miss, x0, k)
    return best[1], best[2]


def main(argv):
    if len(argv) not in (2, 5):
        print("usage: plant_at_stop.py STATE_JSON [MASS_KG DAMPING_NS_PER_M STIFFNESS_N_PER_M]", file=sys.stderr)
        return 2
    state = json.load(open(argv[1]))
    params = [float(a) for a in argv[2:5]] if len(argv) == 5 else []
    x0, k = at_stop(state, *params)
    print(f"{x0:.9f} {k} {state['plant']['x_m']:.9f} {state['plant']['v_mps']:.9f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
