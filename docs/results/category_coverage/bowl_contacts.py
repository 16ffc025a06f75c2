"""D6 of PLAN.md: where on the way in the hand meets the bowl, for the fresh bowl episodes.

    python docs/results/category_coverage/bowl_contacts.py OUT_DIR [POLICY ...]

Re-runs each fresh-set bowl episode (unseen_category objects 40.. of the committed grasp file that are bowls, seed 0,
rounds 0 and 1: the evaluation's own episode specs) tick by tick with collisions on, logs per tick the hand-object
point contacts (the hand bodies touching) and the bowl's displacement, then runs the lift test. Writes
OUT_DIR/bowl_contacts.csv (one row per episode) and prints a summary per policy: first contact tick and first body,
for successes and failures. Default policies: scripted primitive_timed.
"""
import csv
import sys
from collections import Counter
from pathlib import Path

import numpy as np
from pydrake.multibody.tree import BodyIndex

from graspgf_drake.evaluate import EpisodeRunner
from graspgf_drake.evaluation.plan import EpisodeKey, Method
from graspgf_drake.grasps import dataset as gds

REPO = Path(__file__).resolve().parents[3]
FRESH_FROM = 40


def main(out: Path, policies: list[str]) -> None:
    ds = gds.load(REPO / "datasets/grasps/unseen_category.npz")
    names = ds.names_with_grasps()[FRESH_FROM:]
    bowls = [n for n in names if n.startswith("bowl_")]
    runner = EpisodeRunner({"unseen_category": ds}, None, str(REPO / ".cache/objects"), {}, {"close_steps": 25})
    rows = []
    for policy in policies:
        method = Method.parse(policy)
        for name in bowls:
            for rnd in (0, 1):
                key = EpisodeKey(policy, "unseen_category", 0, name, rnd)
                _, spec = runner.spec(key)
                ep, _ = runner.episode(method, name)
                ep.reset(spec)
                st = ep.gd.station
                plant = st.plant
                pc = plant.GetMyContextFromRoot(ep.context)
                obj = int(BodyIndex(st.object_body_index))
                hand = {int(i): plant.get_body(i).name() for i in plant.GetBodyIndices(st.hand)}
                first_tick, first_body, ticks_in_contact, bodies = None, "", 0, Counter()
                while ep.ticks < ep.task.horizon:
                    ep.step()
                    cr = plant.get_contact_results_output_port().Eval(pc)
                    touching = set()
                    for i in range(cr.num_point_pair_contacts()):
                        info = cr.point_pair_contact_info(i)
                        a, b = int(info.bodyA_index()), int(info.bodyB_index())
                        other = b if a == obj else a if b == obj else None
                        if other in hand:
                            touching.add(hand[other])
                    if touching:
                        ticks_in_contact += 1
                        bodies.update(touching)
                        if first_tick is None:
                            first_tick, first_body = ep.ticks, sorted(touching)[0]
                moved_cm = 100 * float(np.linalg.norm(ep._object_pose()[:3] - ep._object_start[:3]))
                result = ep.lift_test()
                rows.append({"policy": policy, "object": name, "round": rnd, "success": bool(result.success),
                             "first_contact_tick": first_tick if first_tick is not None else "",
                             "first_body": first_body, "ticks_in_contact": ticks_in_contact,
                             "moved_cm_at_tick_50": round(moved_cm, 2),
                             "bodies": " ".join(f"{b}:{n}" for b, n in bodies.most_common())})
                print(policy, name, rnd, rows[-1]["success"], first_tick, first_body, ticks_in_contact,
                      rows[-1]["moved_cm_at_tick_50"], flush=True)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "bowl_contacts.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    for policy in policies:
        for ok in (True, False):
            mine = [r for r in rows if r["policy"] == policy and r["success"] == ok]
            ticks = [r["first_contact_tick"] for r in mine if r["first_contact_tick"] != ""]
            print(f"{policy} {'successes' if ok else 'failures'}: {len(mine)}; first contact tick median "
                  f"{np.median(ticks) if ticks else '-'} (range {min(ticks) if ticks else '-'}-{max(ticks) if ticks else '-'}),"
                  f" before tick 25: {sum(t < 25 for t in ticks)}; first bodies {Counter(r['first_body'] for r in mine).most_common(4)};"
                  f" ticks in contact median {np.median([r['ticks_in_contact'] for r in mine]) if mine else '-'}")


if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] in ("-h", "--help"):
        print(__doc__)
        sys.exit(0 if len(sys.argv) > 1 else 2)
    main(Path(sys.argv[1]), sys.argv[2:] or ["scripted", "primitive_timed"])
