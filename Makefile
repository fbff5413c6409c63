# Two2Four kit.  On a fresh clone `make test` and `make demo` set everything up themselves.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= demo_out
# 2 cores are shared by capture, generation and simulation: one BLAS thread each
export OPENBLAS_NUM_THREADS ?= 1
export OMP_NUM_THREADS ?= 1
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: install test demo demo-data bench bench-memory report sheets dogs clean

install: $(STAMP)

# offscreen MuJoCo rendering needs an EGL or OSMesa library (installed when missing, as root)
$(STAMP): pyproject.toml constraints.txt
	@if ! ldconfig -p | grep -q "libEGL_mesa.so\|libOSMesa.so"; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 libosmesa6 >/dev/null; \
	  else echo "note: no EGL/OSMesa library: install libegl1 (or libosmesa6) for preview videos"; fi; fi
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[test]'
	touch $(STAMP)

# one pytest worker per core (each test file stays on one worker, so its module fixtures are
# built once); JOBS=1 runs the suite in one process
JOBS ?= 2
test: install
	$(BIN)/python -m pytest -q -p no:cacheprovider $(if $(filter-out 1,$(JOBS)),-n $(JOBS) --dist loadfile) tests

# the main job on an embedded default: replay the committed tennis session (serve, jump,
# walk) through the whole pipeline -> dog BVH, preview video, stats JSON
demo: install
	$(BIN)/t2f-live --source tests/fixtures/sessions/tennis_jump.jsonl \
	  --bvh $(OUT)/dog.bvh --video $(OUT)/preview.mp4 --json $(OUT)/stats.json

# dataset statistics on the committed fixture (the foundation issue's demo)
demo-data: install
	$(BIN)/t2f-data stats --data tests/fixtures/dog --json $(OUT)/data_stats.json --plot $(OUT)/data_stats.png

bench: install
	$(BIN)/t2f-bench --json $(OUT)/bench_generator.json
	$(BIN)/python -m sim.live.bench --pose-runtime cv2 --json $(OUT)/bench_live.json
	$(BIN)/python -m sim.live.bench --pose-runtime litert --rounds 3 --json $(OUT)/bench_live_litert.json

# peak memory of t2f-retarget and of t2f-live replaying a session, on 10-minute inputs
bench-memory: install
	$(BIN)/python tests/memory_bench.py --minutes 10 --json $(OUT)/bench_memory.json

clean:
	rm -rf $(VENV) $(OUT)

# every measured figure of docs/RESULTS.md (needs ../shared; ~30 min on 2 cores)
SHARED ?= ../shared
R := docs/results
report: install sheets
	mkdir -p docs/img $(R) $(OUT)
	$(BIN)/t2f-data stats --json $(R)/data_stats.json --plot docs/img/data_stats.png
	$(BIN)/t2f-data spikes $(SHARED)/data/mann/D1_053_KAN01_002.bvh --plot docs/img/spikes_D1_053_KAN01_002.png
	$(BIN)/t2f-eval reconstruct --json $(R)/reconstruct.json --plot docs/img/reconstruct_paths.png
	$(BIN)/t2f-eval transfer --json $(R)/transfer.json --markdown $(R)/transfer.md --plots $(OUT)/retarget
	cp $(OUT)/retarget/retarget_dataset-2_walk_normal_001.png $(OUT)/retarget/retarget_002_04.png $(OUT)/retarget/retarget_131_03.png \
	  $(OUT)/retarget/retarget_samp_chair_mo_full.png docs/img/
	$(BIN)/t2f-eval table --json $(R)/table3.json --markdown $(R)/table3.md --plot docs/img/table3.png
	$(BIN)/t2f-bench --json $(R)/bench_generator.json
	$(BIN)/python -m sim.live.bench --pose-runtime cv2 --json $(R)/bench_live.json
	$(BIN)/python -m sim.live.bench --pose-runtime litert --rounds 3 --json $(R)/bench_live_litert.json
	mkdir -p $(OUT)/live
	for v in gvhmr_tennis fall_sit musepose_dance; do \
	  $(BIN)/t2f-live --quiet --source $(SHARED)/data/video/$$v.mp4 --bvh $(OUT)/live/$$v.bvh \
	    --video $(OUT)/live_$$v.mp4 --json $(R)/live_$$v.json || exit 1; done
	for v in jumping_jacks_indoor vertical_jump_one_arm_raised walk_side_turnaround_indoor lunges_dumbbell_front_then_back; do \
	  $(BIN)/t2f-live --quiet --source $(SHARED)/data/video_check/$$v.mp4 --bvh $(OUT)/live/$$v.bvh \
	    --json $(R)/live_$$v.json || exit 1; done
	$(BIN)/t2f-live --quiet --source tests/fixtures/sessions/tennis_jump.jsonl --bvh $(OUT)/live/demo_tennis_session.bvh \
	  --json $(R)/live_demo_tennis_session.json
	$(MAKE) dogs
	$(BIN)/python -c "import cv2; c = cv2.VideoCapture('$(OUT)/live_gvhmr_tennis.mp4'); c.set(1, 140); ok, f = c.read(); cv2.imwrite('docs/img/live_preview.png', f); c = cv2.VideoCapture('$(OUT)/live_fall_sit.mp4'); c.set(1, int(c.get(7) * 0.62)); ok, f = c.read(); cv2.imwrite('docs/img/live_preview_sofa.png', f)"
	$(BIN)/t2f-eval results --dir $(R) -o docs/RESULTS.md

# one contact sheet per behaviour (sim.sheet), rendered by MuJoCo -> docs/img/sheet_NAME.png
# (issue 17: look at them before calling a behaviour done); ~6 min on 2 cores.  Clips from
# $(SHARED)/data/human only (human_check is held out).  Why each clip:
#   walk       Bandai straight walk, 9 s at a steady pace
#   run        Bandai run, the longer of the two run clips (2.2 s)
#   jump       CMU 02_04: stand, one jump, land (auto mode finds jump 0.9-2.5 s)
#   sit        SAMP chair: walks up, sits ~15 s, stands up (auto mode finds sit 14-29 s)
#   lie        CMU 01_08 starts and ends on the ground (pelvis ~4 cm) but auto mode never finds
#              lie there, so those spans are forced to lie
#   puppeteer  Bandai right-hand raise: the one one-hand clip (auto walk+puppeteer)
#   both       Bandai both-hands raise (auto walk+puppeteer)
#   look       the SAMP chair sit's seated span: head turns of -28..+33 deg (its README), front row
, := ,
H := $(SHARED)/data/human
SHEET = $(BIN)/t2f-sim $(OUT)/sheet_$(1).bvh --sheet docs/img/sheet_$(2).png --modes $(OUT)/sheet_$(1).json --sheet-front $(3)
RETARGET = $(BIN)/t2f-retarget $(H)/$(2) -o $(OUT)/sheet_$(1).bvh --json $(OUT)/sheet_$(1).json --threads 1 $(3)
sheets: install
	mkdir -p docs/img $(OUT)
	$(call RETARGET,walk,walk_straight/dataset-2_walk_normal_001.bvh)
	$(call SHEET,walk,walk)
	$(call RETARGET,run,run/dataset-2_run_normal_001.bvh)
	$(call SHEET,run,run)
	$(call RETARGET,jump,jump/002_04.bvh)
	$(call SHEET,jump,jump,--sheet-start 0.5 --sheet-end 3)
	$(call RETARGET,sit,sit_chair/samp_chair_mo_full.npz)
	$(call SHEET,sit,sit,--sheet-start 10 --sheet-end 32)
	$(call SHEET,sit,look,--sheet-start 15 --sheet-end 29)
	$(call RETARGET,lie,sit_partial_playground/001_08.bvh,--mode 0:3.5=lie$(,)19.4:21.8=lie)
	$(call SHEET,lie,lie,--sheet-start 0 --sheet-end 5)
	$(call RETARGET,puppeteer,arm_raise_wave/dataset-2_raise-up-right-hand_normal_001.bvh)
	$(call SHEET,puppeteer,puppeteer)
	$(call RETARGET,both,arm_raise_wave/dataset-2_raise-up-both-hands_normal_001.bvh)
	$(call SHEET,both,both)

# the whole dog on every input (issue 17): every clip of human/ (tuning) and human_check/
# (untuned) retargeted, Table 3 on the check set, and t2f-sim's verdicts on every output,
# the live ones included (run by `make report` after the videos; ~25 min on 2 cores)
dogs: install
	$(BIN)/t2f-eval table --clips $(SHARED)/data/human_check --json $(R)/table3_check.json --markdown $(R)/table3_check.md
	$(BIN)/t2f-eval transfer --clips $(SHARED)/data/human_check --json $(R)/transfer_check.json --markdown $(R)/transfer_check.md
	for set in human human_check; do mkdir -p $(OUT)/dog_$$set; \
	  for c in $$(find $(SHARED)/data/$$set \( -name '*.bvh' -o -name '*.npz' \) -not -path '*/index/*' | sort); do \
	    n=$$(basename $$(dirname $$c))__$$(basename $${c%.*}); \
	    $(BIN)/t2f-retarget $$c -o $(OUT)/dog_$$set/$$n.bvh --threads 1 > /dev/null || exit 1; done; done
	$(BIN)/t2f-eval plausibility $(OUT)/dog_human --jobs 2 --json $(R)/plausibility_human.json --markdown $(R)/plausibility_human.md
	$(BIN)/t2f-eval plausibility $(OUT)/dog_human_check --jobs 2 --json $(R)/plausibility_check.json --markdown $(R)/plausibility_check.md
	$(BIN)/t2f-eval plausibility $(OUT)/live --jobs 2 --json $(R)/plausibility_live.json --markdown $(R)/plausibility_live.md
	$(BIN)/python -c "import json, pathlib; r = pathlib.Path('$(R)'); v = {f.stem[5:]: json.loads(f.read_text()) for f in sorted(r.glob('live_*.json'))}; \
	  (r / 'video_modes.json').write_text(json.dumps({'about': 't2f-live (auto mode): the modes over time', 'videos': {k: {'modes': d['modes'], 'frames': d['frames'], 'seconds': d['seconds']} for k, d in v.items()}}, indent=1))"
