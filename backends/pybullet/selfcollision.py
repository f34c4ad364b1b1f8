"""Which robot link pairs may not collide: MuJoCo's rule (same weld body, or weld parent and child).

MuJoCo groups bodies joined without a joint (URDF fixed joints, and the root fixed to the world)
into one "weld" body and discards contacts inside a weld body and between a weld body and its
parent weld body, except where either is the world. Reproducing the rule here keeps self-contacts
the same on both engines; Bullet's own URDF flags only know parent/child links.
"""

from __future__ import annotations

from itertools import combinations

WORLD = -2   # weld id of links rigidly fixed to the world (the fixed base and what is welded to it)


def weld_ids(parents: dict[int, int], fixed: dict[int, bool], fixed_base: bool = True) -> dict[int, int]:
    """Weld body of every link: the link itself, or its nearest ancestor reached only through fixed joints.

    parents: link -> parent link (the base is -1 with parent None-free: it is absent from `parents`);
    fixed: link -> True where its parent joint is fixed. Links fixed all the way to a fixed base weld to WORLD.
    """
    weld: dict[int, int] = {-1: WORLD if fixed_base else -1}

    def resolve(link: int) -> int:
        if link in weld:
            return weld[link]
        if link not in parents:
            raise KeyError(f"link {link}: no parent given")
        w = resolve(parents[link]) if fixed[link] else link
        weld[link] = w
        return w

    for link in parents:
        resolve(link)
    return weld


def excluded_pairs(parents: dict[int, int], fixed: dict[int, bool], links: list[int] | None = None,
                   fixed_base: bool = True) -> list[tuple[int, int]]:
    """Link pairs (a < b) whose contacts MuJoCo discards, among `links` (default: all links incl. base -1)."""
    weld = weld_ids(parents, fixed, fixed_base)
    parent_of_weld = {w: (weld[parents[w]] if w in parents else None) for w in set(weld.values()) if w != WORLD}
    candidates = sorted(weld) if links is None else sorted(links)
    out = []
    for a, b in combinations(candidates, 2):
        wa, wb = weld[a], weld[b]
        if wa == wb:
            out.append((a, b))
        elif wa != WORLD and wb != WORLD and (parent_of_weld.get(wa) == wb or parent_of_weld.get(wb) == wa):
            out.append((a, b))
    return out
