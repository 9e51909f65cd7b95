# hmd2 — the two newcomer commands: `make demo` and `make test`. Both set themselves up.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
RUNTIME_STAMP := $(VENV)/.runtime-installed

.PHONY: demo test venv runtime-venv lint rust-test py-test golden viewer viewer-screenshot header

# The demo and the viewer need only ONNX Runtime; the tests and training add PyTorch on top.
$(RUNTIME_STAMP): training/requirements-runtime.txt
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r training/requirements-runtime.txt
	touch $(RUNTIME_STAMP)

$(STAMP): $(RUNTIME_STAMP) training/requirements.txt
	$(PY) -m pip install --quiet -r training/requirements.txt
	touch $(STAMP)

runtime-venv: $(RUNTIME_STAMP)

venv: $(STAMP)

demo: runtime-venv
	cargo run --release -p hmd2-cli -- demo --force

lint:
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings
	python3 tools/import_cycles.py --self-test

# hmd2-infer loads ONNX Runtime only from ORT_DYLIB_PATH (or an explicit path): the tests get the
# venv's library (an ORT_DYLIB_PATH already set wins); the binaries look for .venv themselves.
ORT_LIB = $${ORT_DYLIB_PATH:-$$(ls -v $(CURDIR)/$(VENV)/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so* | tail -1)}

rust-test: venv
	ORT_DYLIB_PATH=$(ORT_LIB) cargo test --workspace

py-test: venv
	cd training && ORT_DYLIB_PATH=$(ORT_LIB) ../$(PY) -m pytest -q

test: lint rust-test py-test

# Regenerate include/hmd2.h after a change of the C API in crates/hmd2-ffi (make test fails until
# then: crates/hmd2-ffi/tests/header.rs compares the committed header with the code).
header:
	HMD2_BLESS_HEADER=1 cargo test -p hmd2-ffi --test header

# Rewrite tests/golden/ after a deliberate change of a definition in hmd2-core.
golden:
	cargo run -p hmd2-cli -- golden --out tests/golden

# The replay window on the shipped Aria sample (generates the body with the shipped model).
viewer: runtime-venv
	cargo run --release -p hmd2-viewer -- ../shared/data/aria-mps-sample

# docs/viewer.png, made by the viewer's headless mode (offscreen wgpu; lavapipe without a GPU).
viewer-screenshot: runtime-venv
	cargo run --release -p hmd2-viewer -- ../shared/data/aria-mps-sample --samples 3 --frame 300 --screenshot docs/viewer.png
