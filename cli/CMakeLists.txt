# rigless_cli: the command-line conventions of every rigless binary (cli/cli.h), on CLI11.
add_library(rigless_cli STATIC cli.cc)
target_link_libraries(rigless_cli PUBLIC rigless_base CLI11::CLI11)
rigless_target_warnings(rigless_cli)
