#!/usr/bin/env python3
"""Write the N-mass chain of reference case 5 as a .bg model on stdout.

Masses m joined in a line by a spring k and a damper b in parallel, the first mass tied to
ground the same way, a force F on the last mass; k = m = F = 1, b = 0.1.  States come out in
declaration order p_mass1, q_spring1, p_mass2, q_spring2, ...  Usage: gen_chain.py N > chain.bg
"""
import sys


def chain(n):
    out = []
    w = out.append
    w("# %d-mass chain (reference case 5), written by bench/gen_chain.py %d." % (n, n))
    w("# Mass i sits on 1-junction v<i>; coupling i (spring<i> || damper<i>) sits on 1-junction")
    w("# r<i> that carries v<i> - v<i-1> (0-junction f<i> takes the difference; v0 = 0).")
    w("param m = 1 kg")
    w("param k = 1 N/m")
    w("param b = 0.1 N s/m")
    w("param F = 1 N")
    w("")
    for i in range(1, n + 1):
        w("I mass%d m = m" % i)
        w("C spring%d k = k" % i)
        w("R damper%d r = b" % i)
        w("1 v%d" % i)
        w("1 r%d" % i)
        if i > 1:
            w("0 f%d" % i)
    w("SE force e = F")
    w("")
    for i in range(1, n + 1):
        w("bond v%d -> mass%d" % (i, i))
        if i == 1:
            w("bond v1 -> r1")
        else:
            w("bond v%d -> f%d" % (i, i))
            w("bond f%d -> v%d" % (i, i - 1))
            w("bond f%d -> r%d" % (i, i))
        w("bond r%d -> spring%d" % (i, i))
        w("bond r%d -> damper%d" % (i, i))
    w("bond force -> v%d" % n)
    w("")
    w("output tip_velocity = flow(v%d) m/s" % n)
    return "\n".join(out) + "\n"


def main(argv):
    if len(argv) != 2:
        sys.stderr.write("usage: gen_chain.py N > chain.bg\n")
        return 2
    try:
        n = int(argv[1])
    except ValueError:
        n = 0
    if n < 1:
        sys.stderr.write("gen_chain.py: N must be a positive integer, got %r\n" % argv[1])
        return 2
    sys.stdout.write(chain(n))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
