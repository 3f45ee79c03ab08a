# Thin wrapper: the asset graph lives in sprig, not in make.
MAKEFLAGS += -rR
CARGO ?= cargo
# Where cargo puts its binaries: CARGO_TARGET_DIR, a config's build.target-dir, or target/.
TARGET_DIR := $(shell $(CARGO) metadata --format-version 1 --no-deps 2>/dev/null | sed -n 's/.*"target_directory":"\([^"]*\)".*/\1/p')
SPRIG := $(or $(TARGET_DIR),target)/release/sprig
OUT := build-out

.PHONY: assets preview test check bench samples clean fuzz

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

# Coverage-guided fuzzing (docs/reliability.md): every target of fuzz/ for FUZZ_SECONDS each, one
# job, bounded memory and time per input. Needs a nightly toolchain and `cargo install cargo-fuzz`.
# Not part of `make test`. Seeds: the TGA conformance files and the samples.
FUZZ_SECONDS ?= 120
FUZZ_TARGETS := image_decode trace_svg trace_json manifest runtime_dds runtime_json distance_transforms
fuzz:
	mkdir -p fuzz/corpus/image_decode fuzz/corpus/trace_svg fuzz/corpus/trace_json fuzz/corpus/manifest
	cp tests/data/tga/*/*.tga tests/data/tga/*/*.png assets-src/masks/*.tga fuzz/corpus/image_decode/
	cp assets-src/plants/*.svg fuzz/corpus/trace_svg/
	cp assets-src/plants/*.trace.json fuzz/corpus/trace_json/
	cp assets-src/sprig.toml fuzz/corpus/manifest/
	for target in $(FUZZ_TARGETS); do \
	  mkdir -p fuzz/corpus/$$target fuzz/seeds/$$target; \
	  (cd fuzz && $(CARGO) +nightly fuzz run -s none $$target corpus/$$target seeds/$$target -- \
	    -max_total_time=$(FUZZ_SECONDS) -rss_limit_mb=1024 -timeout=10) || exit 1; \
	done
