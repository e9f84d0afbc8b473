#!/usr/bin/env python3
"""Derive footage sets for another marker colour, or other training frames,
from a footage set that has `truth_anycolor.jsonl` (every helmet wearer with
the helmet's colour, as the hard-hat development sets have).

    derive_sets.py SET COLOUR OUT [SEED]

Writes OUT/frames/ (symbolic links to SET's frames, minus the training
frames), OUT/truth.jsonl (in respectful's truth format) and OUT/train/ (six
frames of SET as PNG with label masks). The recipe is the one the
development sets' SOURCE.md gives, applied to COLOUR:

* a marker is the top 45% of a helmet box (the `markers` of
  `truth_anycolor.jsonl`); faces of COLOUR helmets are `faces`, faces of
  other clear colours (red, blue, green, purple, yellow) are `other_faces`
  with the set's bare heads, and the rest (white, orange, dark) are
  `ignore` boxes (helmet box + 10%);
* a training mask is 255 inside the ellipse inscribed in the top 45% of a
  COLOUR helmet box (scaled to 85%) where the pixel is saturated (S > 0.4,
  V > 0.3) and of COLOUR's hue, and 0 on a random sample (twice the marker
  pixels, at least 200) of the pixels outside every labelled box grown by
  max(8 px, 35% of its size) that fail that test; 128 elsewhere;
* SEED 0 (the default) takes the six frames with the most COLOUR helmets
  for training, as the development sets did; any other SEED takes six
  frames at random among those with at least one, as a user labelling the
  frames they happen to have would.

Needs Python 3 with numpy and Pillow. The frames are never copied.
"""
import json
import os
import random
import sys

import numpy as np
from PIL import Image

HUES = {'red': [(0, 15), (340, 360)], 'orange': [(15, 38)], 'yellow': [(38, 70)],
        'green': [(70, 170)], 'blue': [(170, 260)], 'purple': [(260, 340)]}
CLEAR = {'red', 'blue', 'green', 'purple', 'yellow'}
TRAINING_FRAMES = 6


def helmet(marker):
    """The helmet box (x0, y0, w, h) of a marker, which is its top 45%."""
    return marker['x'] - marker['w'] / 2, marker['y'] - marker['h'] / 2, marker['w'], marker['h'] / 0.45


def hsv(image):
    a = np.asarray(image.convert('RGB')).astype(np.float32) / 255
    mx, mn = a.max(2), a.min(2)
    d = mx - mn
    s = np.where(mx > 0, d / np.maximum(mx, 1e-6), 0)
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    dd = np.maximum(d, 1e-6)
    h = np.where(mx == r, ((g - b) / dd) % 6, np.where(mx == g, (b - r) / dd + 2, (r - g) / dd + 4)) * 60
    return np.where(d > 0, h, 0), s, mx


def main():
    src, colour, out = sys.argv[1], sys.argv[2], sys.argv[3]
    seed = int(sys.argv[4]) if len(sys.argv) > 4 else 0
    lines = [json.loads(line) for line in open(os.path.join(src, 'truth_anycolor.jsonl'))]
    wanted = [sum(1 for f in d['faces'] if f['color'] == colour) for d in lines]
    if seed == 0:
        train = sorted(sorted(range(len(lines)), key=lambda i: (-wanted[i], i))[:TRAINING_FRAMES])
    else:
        with_colour = [i for i in range(len(lines)) if wanted[i] > 0]
        train = sorted(random.Random(seed).sample(with_colour, TRAINING_FRAMES))
    os.makedirs(os.path.join(out, 'frames'), exist_ok=True)
    os.makedirs(os.path.join(out, 'train'), exist_ok=True)
    rng = random.Random(0)
    for k, i in enumerate(train):
        d = lines[i]
        image = Image.open(os.path.join(src, 'frames', d['frame'])).convert('RGB')
        w, h = image.size
        hue, sat, val = hsv(image)
        in_hue = np.zeros(hue.shape, bool)
        for lo, hi in HUES[colour]:
            in_hue |= (hue >= lo) & (hue < hi)
        passes = (sat > 0.4) & (val > 0.3) & in_hue
        yy, xx = np.mgrid[0:h, 0:w]
        marker = np.zeros((h, w), bool)
        for f, m in zip(d['faces'], d['markers']):
            if f['color'] != colour:
                continue
            x0, y0, bw, bh = helmet(m)
            top = 0.45 * bh
            cx, cy, rx, ry = x0 + bw / 2, y0 + top / 2, 0.85 * bw / 2, 0.85 * top / 2
            marker |= (((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2 <= 1) & passes
        near = np.zeros((h, w), bool)
        boxes = [helmet(m) for m in d['markers']]
        boxes += [(o['x'] - o['w'] / 2, o['y'] - o['h'] / 2, o['w'], o['h']) for o in d['other_faces']]
        for x0, y0, bw, bh in boxes:
            g = max(8, 0.35 * max(bw, bh))
            near |= (xx >= x0 - g) & (xx <= x0 + bw + g) & (yy >= y0 - g) & (yy <= y0 + bh + g)
        candidates = np.argwhere(~near & ~passes)
        n = min(len(candidates), max(200, 2 * int(marker.sum())))
        chosen = candidates[rng.sample(range(len(candidates)), n)]
        mask = np.full((h, w), 128, np.uint8)
        mask[marker] = 255
        mask[chosen[:, 0], chosen[:, 1]] = 0
        image.save(os.path.join(out, 'train', f'train{k:02d}.png'))
        Image.fromarray(mask).save(os.path.join(out, 'train', f'train{k:02d}.mask.png'))
    faces_total = 0
    with open(os.path.join(out, 'truth.jsonl'), 'w') as truth:
        index = 0
        for i, d in enumerate(lines):
            if i in train:
                continue
            faces, markers, other, ignore = [], [], [], []
            for f, m in zip(d['faces'], d['markers']):
                if f['color'] == colour:
                    faces.append(f)
                    markers.append(m)
                elif f['color'] in CLEAR:
                    other.append(f)
                else:
                    x0, y0, bw, bh = helmet(m)
                    ignore.append({'x': x0 + bw / 2, 'y': y0 + bh / 2, 'w': 1.1 * bw, 'h': 1.1 * bh})
            other += d['other_faces']
            link = os.path.join(out, 'frames', d['frame'])
            if not os.path.lexists(link):
                os.symlink(os.path.abspath(os.path.join(src, 'frames', d['frame'])), link)
            truth.write(json.dumps({'frame': d['frame'], 'index': index, 'width': d['width'], 'height': d['height'],
                                    'faces': faces, 'markers': markers, 'other_faces': other,
                                    'ignore': ignore}) + '\n')
            index += 1
            faces_total += len(faces)
    print(f'{out}: {index} frames, {faces_total} {colour} faces; training frames', [lines[i]['frame'] for i in train])


if __name__ == '__main__':
    main()
