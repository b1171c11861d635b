#!/usr/bin/env bash
# Retakes the README's explorer screenshots and session GIF (headless, lavapipe), with the
# commands the README quotes beside each picture. Open each before committing it.
#
#   scripts/screenshots.sh [BIN]
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-${CARGO_TARGET_DIR:-target}/debug/articulate}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
shot() {
    local name=$1
    shift
    "$bin" explore --headless --every 0 --screenshots "$tmp/$name" "$@" > "$tmp/$name.log" 2>&1 \
        || { cat "$tmp/$name.log"; exit 1; }
    local last
    last=$(ls "$tmp/$name"/*.png | sort | tail -1)
    cp "$last" "screenshots/$name.png"
    echo "screenshots/$name.png"
}
shot explorer-slider-cpp --steps 4 --compare --domain slider --seed 1000002 --agent cpp \
    --prior assets/priors/faithful-L100/slider.safetensors
shot explorer-door-cpp --steps 100 --compare --domain door --seed 1000003 --agent cpp
shot explorer-help --steps 1 --help-overlay --domain slider --seed 1000002 --agent cpp
shot explorer-two-priors --steps 3 --compare --domain slider --seed 1000002 --agent cpp \
    --prior assets/priors/faithful-L100/slider.safetensors --prior-b assets/priors/slider.safetensors
shot explorer-door-side --steps 1 --domain door --seed 1000003 --agent cpp \
    --prior assets/priors/faithful-L100/door.safetensors --prior-b assets/priors/door.safetensors
# #28: the 3D view in the realistic style (V) with the prior trained on randomised images, whose
# context image is drawn as it was trained; the gripper holds the handle of the last interaction.
# The door: the same, the 3D view in the reference style.
shot explorer-realistic-slider --steps 2 --realistic --domain slider --seed 1000003 --agent cpp \
    --prior assets/priors/realistic-L100/slider.safetensors
shot explorer-gripper-door --steps 3 --domain door --seed 1000002 --agent cpp \
    --prior assets/priors/realistic-L100/door.safetensors
# search.redundant_correlation (the wrong-prior recipe): the acquisition map greys what
# exploration passes over, so its brightest free point is the agent's next try.
shot explorer-passed-over --config experiments/recipes/wrong-prior-guards.toml --steps 6 --domain door \
    --seed 1000003 --agent cpp-fitted --prior assets/priors/faithful-L100/door.safetensors
"$bin" explore --headless --steps 100 --every 0 --domain door --seed 1000003 --agent cpp \
    --prior assets/priors/paper-plus-L100/door.safetensors --screenshots "$tmp/gif" --gif screenshots/cpp-door-session.gif \
    > "$tmp/gif.log" 2>&1 || { cat "$tmp/gif.log"; exit 1; }
echo screenshots/cpp-door-session.gif
# The closed loop live (experiments/continual/demo.toml from an empty folder): 17 stream
# sliders, three retrains; the screenshot is the end, the GIF every 8th frame.
"$bin" explore --headless --continual experiments/continual/demo.toml --continual-out "$tmp/continual-run" \
    --steps 17 --screenshots "$tmp/continual" --gif screenshots/continual-session.gif \
    > "$tmp/continual.log" 2>&1 || { cat "$tmp/continual.log"; exit 1; }
cp "$tmp/continual/explorer-continual-slider.png" screenshots/
echo screenshots/explorer-continual-slider.png screenshots/continual-session.gif
