// Loads a .glb with three.js's GLTFLoader (what most web viewers use), plays its first animation to
// TIME seconds with an AnimationMixer, and prints one JSON line: what the loader built, and
// world-space positions and normals of chosen vertices with the morph weights the animation set,
// computed as three.js's shaders do (base + sum of weight * target, normals renormalized), or, for
// a skinned mesh, by its skeleton as posed by the animation (SkinnedMesh.applyBoneTransform: the
// first four joint weights, renormalized by the loader, as three.js skins on the GPU). Used by
// the test suite to check that npt's outputs, quantized ones included, play in three.js as meant.
// Usage: node three_load.mjs FILE TIME VERTEX...
import { readFileSync } from "node:fs";
import { AnimationMixer, Matrix3, Vector3 } from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";

const [file, timeArg, ...vertexArgs] = process.argv.slice(2);
if (!file) {
  console.error("usage: node three_load.mjs FILE TIME VERTEX...");
  process.exit(2);
}
const bytes = readFileSync(file);
const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
new GLTFLoader().parse(
  buffer,
  "",
  (gltf) => {
    let mesh = null;
    gltf.scene.traverse((o) => {
      if (o.isMesh && !mesh) mesh = o;
    });
    const g = mesh.geometry;
    const positionTargets = g.morphAttributes.position ?? [];
    const normalTargets = g.morphAttributes.normal ?? [];
    if (gltf.animations.length > 0) {
      const mixer = new AnimationMixer(gltf.scene);
      mixer.clipAction(gltf.animations[0]).play();
      mixer.setTime(Number(timeArg));
    }
    // After the mixer: joints' world matrices follow the pose it set.
    gltf.scene.updateMatrixWorld(true);
    const skinned = mesh.isSkinnedMesh === true;
    const weights = mesh.morphTargetInfluences ?? [];
    const normalMatrix = new Matrix3().getNormalMatrix(mesh.matrixWorld);
    const points = [];
    const normals = [];
    for (const i of vertexArgs.map(Number)) {
      // getX/Y/Z undo the int16/int8 normalization (and fill sparse accessors); glTF morph
      // targets are relative.
      const p = new Vector3().fromBufferAttribute(g.attributes.position, i);
      const n = new Vector3().fromBufferAttribute(g.attributes.normal, i);
      if (skinned) {
        mesh.applyBoneTransform(i, p);
        points.push(p.applyMatrix4(mesh.matrixWorld).toArray());
        continue;
      }
      weights.forEach((w, t) => {
        if (w === 0) return;
        p.addScaledVector(new Vector3().fromBufferAttribute(positionTargets[t], i), w);
        n.addScaledVector(new Vector3().fromBufferAttribute(normalTargets[t], i), w);
      });
      points.push(p.applyMatrix4(mesh.matrixWorld).toArray());
      normals.push(n.applyMatrix3(normalMatrix).normalize().toArray());
    }
    console.log(
      JSON.stringify({
        file,
        vertices: g.attributes.position.count,
        positionType: g.attributes.position.array.constructor.name,
        normalType: g.attributes.normal.array.constructor.name,
        positionTargets: positionTargets.length,
        activeTargets: weights.filter((w) => w !== 0).length,
        normalTargets: normalTargets.length,
        animations: gltf.animations.map((a) => ({ name: a.name, tracks: a.tracks.length, duration: a.duration })),
        skinned,
        bones: skinned ? mesh.skeleton.bones.length : 0,
        boneNames: skinned ? mesh.skeleton.bones.slice(0, 3).map((b) => b.name) : [],
        points,
        normals,
      }),
    );
  },
  (e) => {
    console.log(JSON.stringify({ file, error: String(e) }));
    process.exit(1);
  },
);
