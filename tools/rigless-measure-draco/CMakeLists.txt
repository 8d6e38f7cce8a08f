# Measures Draco sizes/times and proxy build times on real meshes (docs/draco.md, docs/proxy.md).
add_executable(rigless-measure-draco main.cc)
# assimp only to read whole .glb characters (Frog) as one mesh for the proxy timings.
target_link_libraries(rigless-measure-draco PRIVATE rigless_core assimp::assimp)
rigless_target_warnings(rigless-measure-draco)
