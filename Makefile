# Thin wrapper: the asset graph lives in sprig, not in make.
MAKEFLAGS += -rR
CARGO ?= cargo
SPRIG := target/release/sprig
OUT := build-out

.PHONY: assets test check bench samples clean

# Build sprig, convert assets-src/ into build-out/.
assets:
	$(CARGO) build --release --bin sprig
	@mkdir -p $(OUT)/sdf
	$(SPRIG) sdf assets-src/masks/terrain.tga -o $(OUT)/sdf/terrain.tga -o $(OUT)/sdf/terrain.pfm

# Everything CI checks: formatting, lints, every test of the workspace.
test:
	$(CARGO) fmt --all --check
	$(CARGO) clippy --workspace --all-targets -- -D warnings
	$(CARGO) test --workspace

check: test

bench:
	$(CARGO) bench --workspace

# Regenerate the committed sample sources in assets-src/.
samples:
	$(CARGO) run --release --bin sprig-samples -- assets-src

clean:
	rm -rf $(OUT)
