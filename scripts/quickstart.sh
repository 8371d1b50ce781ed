#!/usr/bin/env bash
# The main job on the embedded defaults: train 8 Amoeba skills, evaluate them, draw the
# paper's figures, film the skills and write the run's page. Writes runs/a8/ (eval.json,
# figs/, skills.mp4, tour.mp4, report.html).
set -euo pipefail
cd "$(dirname "$0")/.."
SB=.venv/bin/sags-brax
$SB train --env amoeba --skills 8 --seed 0 --out runs/a8 --force
$SB figures --run runs/a8 --out runs/a8/figs --formats png
$SB render --run runs/a8 --out runs/a8/skills.mp4 --random 4
$SB render --run runs/a8 --out runs/a8/tour.mp4 --waypoints "0.6,0.6 -0.6,0.6 -0.6,-0.6 0.6,-0.6" --steps 800
page=$($SB report --run runs/a8)  # the figures and videos above, in one page
echo "done: runs/a8/eval.json, runs/a8/figs/, runs/a8/skills.mp4, runs/a8/tour.mp4"
echo "open the run's page: $page"
