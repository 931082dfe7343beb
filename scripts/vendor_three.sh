#!/usr/bin/env bash
# Vendor three.js for the /viewer page (served offline on a robot LAN, no CDN): the files the
# page imports, from the npm package, into service/scenegrasp/api/viewer/vendor/three.
set -euo pipefail
cd "$(dirname "$0")/.."
VERSION=${1:-0.187.0}
tmp=$(mktemp -d)
(cd "$tmp" && npm pack "three@$VERSION" --silent >/dev/null && tar xzf "three-$VERSION.tgz")
out=service/scenegrasp/api/viewer/vendor/three
rm -rf "$out" && mkdir -p "$out/build" "$out/examples/jsm/loaders" "$out/examples/jsm/utils" "$out/examples/jsm/controls"
cp "$tmp/package/LICENSE" "$out/"
cp "$tmp/package/build/three.module.js" "$tmp/package/build/three.core.js" "$out/build/"
cp "$tmp/package/examples/jsm/loaders/GLTFLoader.js" "$out/examples/jsm/loaders/"
cp "$tmp/package/examples/jsm/utils/BufferGeometryUtils.js" "$tmp/package/examples/jsm/utils/SkeletonUtils.js" "$out/examples/jsm/utils/"
cp "$tmp/package/examples/jsm/controls/OrbitControls.js" "$out/examples/jsm/controls/"
echo "three $VERSION" > "$out/VERSION"
rm -rf "$tmp"
