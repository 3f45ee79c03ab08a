# Thin wrapper: the asset graph lives in sprig, not in make.
MAKEFLAGS += -rR
CARGO ?= cargo
SPRIG := target/release/sprig
OUT := build-out

.PHONY: assets test check bench samples clean

# Build sprig, convert assets-src/ into build-out/.
assets:
	$(CARGO) build --release --bin sprig
	$(SPRIG) sdf assets-src/masks/terrain.tga --mips -o $(OUT)/sdf/terrain.dds -o $(OUT)/sdf/terrain.r32f.dds \
	    -o $(OUT)/sdf/terrain.tga -o $(OUT)/sdf/terrain.pfm
	$(SPRIG) sdf assets-src/masks/terrain.tga --downsample 8 --mips -o $(OUT)/sdf/terrain-small.dds
	$(SPRIG) sdf assets-src/masks/thin-features.tga --mips -o $(OUT)/sdf/thin-features.dds -o $(OUT)/sdf/thin-features.pfm
	$(SPRIG) sdf assets-src/masks/antialiased.tga --subpixel --mips -o $(OUT)/sdf/antialiased.dds \
	    -o $(OUT)/sdf/antialiased.pfm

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
