"""Run by KiCad 6's own Python (Debian's kicad puts ``pcbnew`` in the system python3), not pendulab's.

Reads from standard input a JSON list of boards, each ``{"name", "components": {ref: footprint},
"nets": {net: [[ref, pin], ...]}}`` (a pendulab KiCad netlist, as tests/test_kicad.py reads it),
and for each builds a KiCad board the way Pcbnew's "Update PCB from netlist" does: every footprint
loaded from KiCad's installed standard library, every pin the netlist wires found as a pad of it and
given its net. The board is saved as ``.kicad_pcb`` and loaded back by KiCad. Prints one JSON line:
KiCad's version, the problems (a footprint missing from the library, a pin its footprint lacks) and
each reloaded board's {ref: {pad: net}}.
"""
import json
import os
import sys
import tempfile

import pcbnew

LIBDIR = os.environ.get("KICAD6_FOOTPRINT_DIR", "/usr/share/kicad/footprints")


def build(spec, problems):
    board = pcbnew.BOARD()
    fps = {}
    for ref, fpid in sorted(spec["components"].items()):
        lib, name = fpid.split(":", 1)
        fp = pcbnew.FootprintLoad(os.path.join(LIBDIR, lib + ".pretty"), name)
        if fp is None:
            problems.append(f"{spec['name']}: {ref}'s footprint {fpid} is not in KiCad's library ({LIBDIR})")
            continue
        fp.SetReference(ref)
        board.Add(fp)
        fps[ref] = fp
    for code, (net, nodes) in enumerate(sorted(spec["nets"].items()), start=1):
        item = pcbnew.NETINFO_ITEM(board, net, code)
        board.Add(item)
        for ref, pin in nodes:
            if ref not in fps:
                continue
            pads = [p for p in fps[ref].Pads() if p.GetNumber() == pin]
            if not pads:
                problems.append(f"{spec['name']}: {ref}'s footprint {spec['components'][ref]} has no pad {pin} "
                                f"(net {net})")
            for p in pads:
                p.SetNet(item)
    return board


def main():
    specs = json.load(sys.stdin)
    problems, boards = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for spec in specs:
            path = os.path.join(tmp, spec["name"] + ".kicad_pcb")
            pcbnew.SaveBoard(path, build(spec, problems))
            back = pcbnew.LoadBoard(path)
            boards[spec["name"]] = {fp.GetReference(): {p.GetNumber(): p.GetNetname() for p in fp.Pads()}
                                    for fp in back.GetFootprints()}
    print(json.dumps({"version": pcbnew.GetBuildVersion(), "problems": problems, "boards": boards}))


if __name__ == "__main__":
    main()
