# Thin wrapper: the asset graph lives in sprig, not in make.
MAKEFLAGS += -rR
CARGO ?= cargo
# Where cargo puts its binaries: CARGO_TARGET_DIR, a config's build.target-dir, or target/.
TARGET_DIR := $(shell $(CARGO) metadata --format-version 1 --no-deps 2>/dev/null | sed -n 's/.*"target_directory":"\([^"]*\)".*/\1/p')
SPRIG := $(or $(TARGET_DIR),target)/release/sprig
OUT := build-out

.PHONY: assets preview test check bench samples clean

# Build sprig, let its graph bring build-out/ up to date (every scene's closure), then load and
# simulate every built scene. The `+` hands make's jobserver to sprig, so `make -jN assets` never
# runs more than N jobs in all.
assets:
	$(CARGO) build --release --bin sprig
	+$(SPRIG) build
	$(SPRIG) check

# Every scene and plant (and their parts) drawn into a gallery: preview/index.html (docs/preview.md).
# `make preview WATCH=1` keeps it fresh while you edit assets-src/.
PREVIEW_OUT ?= preview
preview:
	$(CARGO) build --release --bin sprig
	+$(SPRIG) preview -o $(PREVIEW_OUT) $(if $(WATCH),--watch)

# Everything CI checks: formatting, lints, every test of the workspace, the API docs.
test:
	$(CARGO) fmt --all --check
	$(CARGO) clippy --workspace --all-targets -- -D warnings
	$(CARGO) test --workspace
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --workspace --no-deps

check: test

bench:
	$(CARGO) bench --workspace

# Regenerate the committed sample sources in assets-src/.
samples:
	$(CARGO) run --release --bin sprig-samples -- assets-src

clean:
	@if [ -x $(SPRIG) ]; then $(SPRIG) clean; else rm -rf $(OUT); fi
