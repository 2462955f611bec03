#!/usr/bin/env bash
# A new user's trial of the installed tool: a new virtualenv outside the checkout,
# `pip install <checkout>` (not editable), then the command from another folder:
# count a real flight, predict on a folder of photos, a smoke training run, and a check that
# nothing was written inside site-packages.
#   bash scripts/fresh_venv_trial.sh [WORKDIR]      (about 3-5 minutes on 2 cores)
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
DATA=${FACADE_DATA_DIR:-$ROOT/../shared/data}
WORK=${1:-$(mktemp -d)}
export NO_ALBUMENTATIONS_UPDATE=1
step() { printf '\n== %s\n' "$*"; }

step "install into $WORK/venv"
python3 -m venv "$WORK/venv"
"$WORK/venv/bin/python" -m pip install -q --upgrade pip 2>&1 | grep -v '^WARNING: Location' || true
"$WORK/venv/bin/python" -m pip install -q "$ROOT" 2>&1 | grep -v '^WARNING: Location' | grep -iv 'warning' | tail -3 || true
WC="$WORK/venv/bin/windowcount"
SITE=$("$WORK/venv/bin/python" -c 'import windowcount, os; print(os.path.dirname(windowcount.__file__))')
case "$SITE" in "$ROOT"*) echo "FAIL: imported from the checkout ($SITE)"; exit 1;; esac
touch "$WORK/marker"
mkdir -p "$WORK/run" && cd "$WORK/run"

step "windowcount --version; count --help (head)"
"$WC" --version
"$WC" count --help | head -5

step "count a real Bakul flight with the packaged model"
"$WC" count "$DATA/iiith_bakul_uav/sample_seq_data/001_new" output_dir=bakul1 progress=false
python3 -c "import json; d=json.load(open('bakul1/count.json')); p=d['provenance']; print('W', d['windows'], 'S', d['storeys'], '| model', p['model']['file'], p['model']['sha256'][:12], '| version', p['version'])"

step "predict on a folder of photos"
mkdir -p photos && cp "$DATA"/cmp_facade/base/cmp_b000{1,2,3}.jpg photos/
"$WC" predict source=photos output_dir=pred progress=false
ls pred
head -3 pred/detections.csv

step "train experiment=smoke (a few generated flights: no dataset needed)"
"$WC" train experiment=smoke output_dir=smoke logger=csv
ls smoke smoke/checkpoints

step "nothing written inside site-packages; outputs only in the working folder"
NEW=$(find "$SITE" -newer "$WORK/marker" -type f ! -name '*.pyc' | head -5)
if [ -n "$NEW" ]; then echo "FAIL: written inside site-packages: $NEW"; exit 1; fi
ls "$WORK/run"
echo "OK: fresh-venv trial passed ($WORK)"
