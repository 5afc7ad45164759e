# Set-up and main jobs. Both targets create or reuse .venv/ in the repo root.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench install clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev]'
	# pysodmetrics pulls plain opencv-python-headless, whose cv2/ would shadow the pinned
	# contrib build (cv2.saliency, SIFT): remove it and lay the contrib files down again.
	$(BIN)/pip uninstall -q -y opencv-python-headless || true
	$(BIN)/pip install -q --force-reinstall --no-deps opencv-contrib-python-headless==5.1.0.95
	$(BIN)/python -c "import cv2; assert cv2.__version__.startswith('5.1') and hasattr(cv2, 'saliency')"
	touch $(STAMP)

install: $(STAMP)

## make demo: extraction over the sample images -> demo/index.html
demo: $(STAMP)
	$(BIN)/curiosa extract tests/fixtures/images --out demo
	@echo "open demo/index.html"

## make test: the whole test suite
test: $(STAMP)
	$(BIN)/ruff check curiosa tests
	$(BIN)/python -m pytest -q tests

lint: $(STAMP)
	$(BIN)/ruff check curiosa tests
	$(BIN)/ruff format --check curiosa tests

bench: $(STAMP)
	$(BIN)/curiosa bench speed

clean:
	rm -rf $(VENV) demo
