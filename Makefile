# pastel: `make demo` and `make test` do all set-up on a fresh machine.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.pastel-installed

.PHONY: demo test test-e2e test-gpu lint install system-deps bench clean

# torch first, exactly pinned: it resolves to the local CPU wheel; an open range
# would pull a multi-GB CUDA build.
$(STAMP): pyproject.toml requirements/torch.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet -r requirements/torch.txt
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP) system-deps

system-deps:
	@scripts/system-deps.sh

# The demo scene at the default preset, then a small room seen from near one wall (its report page shows the
# search radius R relaxed: no point lies R behind the spherical centre), then a real handheld video, which
# has no evaluation views and is scored on its held-out frames. SfM cannot place that clip and, at 160x90, its
# parallax cannot be measured, so the rotation-only fallback is forced (its report flags the cameras).
demo: install
	$(BIN)/pastel demo
	$(BIN)/pastel demo --scene-preset tiny --scene-shape room --seed 4 --preset smoke
	$(BIN)/pastel run tests/data/video/cockatoo.mp4 --out $${PASTEL_HOME:-.pastel}/runs/cockatoo --preset smoke \
		--set ingest.casual.frame_step=20 --set ingest.casual.max_side_px=160 \
		--set estimate.rotation_max_parallax=1

# Both tiers run TEST_WORKERS pytest processes (pytest-xdist), each test module whole on one of them
# (tests/conftest.py groups them); TEST_WORKERS=0 runs everything in one process.
TEST_WORKERS ?= 2
WORKERS := $(if $(filter 0,$(TEST_WORKERS)),,-n $(TEST_WORKERS) --dist loadgroup)

# The fast tier: every unit and stage test, and one smoke `pastel run` of the tiny scene (about 4 min on 2 cores,
# 5 on a fresh clone, which first compiles the kernels, two processes at once).
test: install
	$(BIN)/python -m pytest -q -m "not e2e" --durations=15 --compile-kernels-first $(WORKERS)

# The long tier: whole pipelines at the default preset, dataset jobs on every runner, the crash matrix, the
# deployment worker, the real videos, ablations, benchmark nights and whole benchmarks (about 14 min on 2 cores).
test-e2e: install
	$(BIN)/python -m pytest -q -m e2e --durations=15 $(WORKERS)

# On a CUDA machine (docs/testing.md): torch's CUDA build of the same version, gsplat compiled against it
# (the gpu extra), then the tests marked gpu; it stops at once when there is no CUDA device or no gsplat.
GPU_TORCH_INDEX ?= https://download.pytorch.org/whl/cu130
GPU_STAMP := $(VENV)/.pastel-gpu-installed

$(GPU_STAMP): $(STAMP)
	$(BIN)/pip install --quiet --force-reinstall --no-deps --index-url $(GPU_TORCH_INDEX) -r requirements/torch.txt
	$(BIN)/pip install --quiet --no-build-isolation -e '.[dev,gpu]'
	touch $(GPU_STAMP)

test-gpu: $(GPU_STAMP) system-deps
	$(BIN)/python -c "import torch, gsplat; assert torch.cuda.is_available(), 'torch sees no CUDA device'"
	$(BIN)/python -m pytest -q -m gpu -rs --durations=15

lint: install
	$(BIN)/ruff check pastel_core tasks flows bench tests

bench: install
	$(BIN)/pastel bench synth --json

clean:
	rm -rf .pastel .pytest_cache
