# Measures Draco sizes/times and proxy build times on real meshes (docs/draco.md, docs/proxy.md).
add_executable(rigless-measure-draco main.cc)
target_link_libraries(rigless-measure-draco PRIVATE rigless_codec rigless_io rigless_preprocess rigless_cli)
rigless_target_warnings(rigless-measure-draco)
