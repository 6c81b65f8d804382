#!/usr/bin/env bash
# Rebuilds testdata/panoramas/ from the CC0 indoor HDR panoramas of the npm package
# @pmndrs/assets (Poly Haven HDRIs, 512 x 256 EXR, base64 inside JS modules).
#
# Needs: npm, a C++ compiler, libopenexr-dev (Debian 12), python3-numpy, python3-pil.
# Usage: bash scripts/make-testdata.sh [VERSION]   (default 1.7.0, the version the files came from)
# Works in a temporary folder; writes only testdata/panoramas/ (*.jpg, *.csv, lab.ppm).
set -euo pipefail
version=${1:-1.7.0}
repo=$(cd "$(dirname "$0")/.." && pwd)
out="$repo/testdata/panoramas"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
npm pack --silent "@pmndrs/assets@$version" >/dev/null
tar xzf pmndrs-assets-*.tgz
grep -q '"license": "CC0-1.0"' package/package.json || { echo "licence is not CC0-1.0" >&2; exit 1; }

# EXR (DWA compression) -> raw float RGB, with OpenEXR's own reader.
cat > exr2raw.cc <<'CC'
#include <ImfArray.h>
#include <ImfRgbaFile.h>
#include <cstdio>
int main(int argc, char** argv) {
  Imf::RgbaInputFile in(argv[1]);
  const Imath::Box2i dw = in.dataWindow();
  const int w = dw.max.x - dw.min.x + 1, h = dw.max.y - dw.min.y + 1;
  Imf::Array2D<Imf::Rgba> px(h, w);
  in.setFrameBuffer(&px[0][0] - dw.min.x - dw.min.y * w, 1, w);
  in.readPixels(dw.min.y, dw.max.y);
  std::FILE* f = std::fopen(argv[2], "wb");
  std::fprintf(f, "%d %d\n", w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float v[3] = {px[y][x].r, px[y][x].g, px[y][x].b};
      std::fwrite(v, sizeof v, 1, f);
    }
  return std::fclose(f) == 0 ? 0 : 1;
}
CC
c++ -O2 -o exr2raw exr2raw.cc $(pkg-config --cflags --libs OpenEXR)

mkdir -p "$out"
for name in apartment hall lab lobby studio warehouse workshop; do
  sed -e "s/^export default 'data:application\/exr;base64,//" -e "s/'\$//" \
    "package/hdri/$name.exr.js" | tr -d '\n' | base64 -d > "$name.exr"
  ./exr2raw "$name.exr" "$name.raw"
  # Tone map: exposure that puts the log-average luminance at 0.18 (Reinhard's key), the global
  # Reinhard operator with the white point at the 99.5th percentile, then the sRGB curve.
  /usr/bin/python3 - "$name.raw" "$out/$name.jpg" <<'PY'
import sys
import numpy as np
from PIL import Image
with open(sys.argv[1], "rb") as f:
    w, h = map(int, f.readline().split())
    rgb = np.frombuffer(f.read(), dtype=np.float32).reshape(h, w, 3).astype(np.float64)
rgb = np.nan_to_num(np.clip(rgb, 0, None))
lum = 0.2126 * rgb[..., 0] + 0.7152 * rgb[..., 1] + 0.0722 * rgb[..., 2]
key = np.exp(np.mean(np.log(lum + 1e-6)))
l = 0.18 / key * lum
white = np.percentile(l, 99.5)
ld = l * (1 + l / white**2) / (1 + l)
scale = np.where(lum > 0, ld / np.maximum(lum, 1e-12), 0)
c = np.clip(rgb * scale[..., None], 0, 1)
srgb = np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)
Image.fromarray((srgb * 255 + 0.5).astype(np.uint8)).save(sys.argv[2], quality=95,
                                                          subsampling=0, optimize=True)
PY
  printf 'image,x_m,y_m,yaw_deg\n%s.jpg,0,0,0\n' "$name" > "$out/$name.csv"
  echo "wrote $out/$name.jpg and $name.csv"
done
# core's tests read one panorama without an image library: the lab, decoded, as binary PPM.
/usr/bin/python3 -c 'import sys; from PIL import Image; Image.open(sys.argv[1]).convert("RGB").save(sys.argv[2])' \
  "$out/lab.jpg" "$out/lab.ppm"
echo "wrote $out/lab.ppm"
