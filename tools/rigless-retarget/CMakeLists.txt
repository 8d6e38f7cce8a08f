# rigless-retarget: in-process pose transfer of a clip onto a character with a model file
# (the README's main job until the service's client CLI takes it over).
add_executable(rigless-retarget main.cc)
target_link_libraries(rigless-retarget PRIVATE rigless_core)
rigless_target_warnings(rigless-retarget)
