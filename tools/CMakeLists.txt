# Small C++ tools of the rig.
add_subdirectory(model_cli)
add_subdirectory(can_pacer)
add_subdirectory(loop)
add_subdirectory(sil)
add_subdirectory(can2lcm)
add_subdirectory(stall)
add_subdirectory(faultbridge)
