#!/usr/bin/env python3
"""Pool `respectful eval --json` and `respectful mask --json` runs over
several footage sets, and count what the ellipses cost other people.

    summarize.py SET_DIR:EVAL.json:MASK.jsonl ...

For each set: the faces of the truth missed (any pixel left visible), the
face pixels left visible, the frames with an ellipse that covers nothing
it should, and the share of the truth's `other_faces` pixels (bare heads,
hats of other colours) that some ellipse paints. Faces are the ellipses
inscribed in the truth boxes, as `eval` scores them. Prints one line per
set and the pooled figures.
"""
import json
import sys


def painted(truth_path, mask_path):
    """(other-face pixels, of them inside an ellipse) over a set."""
    masks = {}
    for line in open(mask_path):
        m = json.loads(line)
        masks[m['frame']] = m['ellipses']
    total = covered = 0
    for line in open(truth_path):
        t = json.loads(line)
        ellipses = masks.get(t['frame'], [])
        for o in t.get('other_faces', []):
            for py in range(int(o['y'] - o['h'] / 2), int(o['y'] + o['h'] / 2) + 1):
                for px in range(int(o['x'] - o['w'] / 2), int(o['x'] + o['w'] / 2) + 1):
                    cx, cy = px + 0.5, py + 0.5
                    if ((cx - o['x']) / (o['w'] / 2)) ** 2 + ((cy - o['y']) / (o['h'] / 2)) ** 2 > 1:
                        continue
                    total += 1
                    covered += any(((cx - e['x']) / e['rx']) ** 2 + ((cy - e['y']) / e['ry']) ** 2 <= 1
                                   for e in ellipses)
    return total, covered


def main():
    keys = ['faces', 'missed', 'face_px', 'visible_px', 'frames', 'stray', 'other_px', 'painted_px']
    pooled = dict.fromkeys(keys, 0)
    for arg in sys.argv[1:]:
        set_dir, eval_json, mask_jsonl = arg.split(':')
        rows = json.load(open(eval_json))['runs'][0]['rows']
        other, paint = painted(f'{set_dir}/truth.jsonl', mask_jsonl)
        one = dict(zip(keys, [sum(r['faces'] for r in rows), sum(r['missed_faces'] for r in rows),
                              sum(r['face_area_px'] for r in rows), sum(r['face_uncovered_px'] for r in rows),
                              len(rows), sum(1 for r in rows if r['stray_ellipses'] > 0), other, paint]))
        for k in keys:
            pooled[k] += one[k]
        print(f"{set_dir}: missed {one['missed']}/{one['faces']}, "
              f"face px visible {100 * one['visible_px'] / max(one['face_px'], 1):.2f}%, "
              f"others' face px painted {100 * one['painted_px'] / max(one['other_px'], 1):.1f}%")
    p = pooled
    print(f"pooled over {len(sys.argv) - 1} sets: missed {p['missed']}/{p['faces']} = "
          f"{100 * p['missed'] / max(p['faces'], 1):.1f}%, face px visible {100 * p['visible_px'] / max(p['face_px'], 1):.2f}%, "
          f"frames with a stray ellipse {100 * p['stray'] / max(p['frames'], 1):.1f}%, "
          f"others' face px painted {100 * p['painted_px'] / max(p['other_px'], 1):.1f}%")


if __name__ == '__main__':
    main()
