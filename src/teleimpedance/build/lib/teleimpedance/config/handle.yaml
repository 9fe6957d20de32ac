# The printed handle, the cube body and the Core2 tray (teleimpedance.hardware.cad.HandleDesign).
# The cube's side and its height above the grasp point are NOT here: they come from cube.yaml
# (cube_size, and the interface frame I in the T_AiI of the faces), so the printed parts always
# match what the tracker assumes. Every length in metres; the STLs are written in millimetres.
#
# Frame: the interface frame I (the grasp point, the middle of the grip), z up towards the cube,
# x towards marker face 0; the operator holds the handle with the Core2's screen facing -x.

# Grip: a square bar with rounded edges, centred on I.
grip_width: 0.034              # side of the grip's square cross-section [m]
grip_corner_radius: 0.006      # edge rounding of the grip [m]
grip_length: 0.095             # length of the grip, centred on the grasp point [m]

# Cube mount (the sixth face): a flange on top of the handle, sunk into a recess in the cube's
# bottom face, four M3 screws from below into heat-set inserts in the cube, one key pin at +x.
flange_size: 0.050             # side of the square flange [m]
flange_thickness: 0.004        # flange thickness = depth of the recess in the cube [m]
fit_clearance: 0.0002          # gap per side between mating printed faces [m]
mount_screw_spacing: 0.040     # square pattern of the four cube screws [m]
key_pin_diameter: 0.004        # orientation pin on the flange, at +x [m]
key_pin_height: 0.003          # [m]
key_pin_offset: 0.012          # distance of the pin from the axis, along +x [m]

# Fasteners (M3 throughout).
screw_clearance_diameter: 0.0034   # M3 through hole [m]
screw_head_diameter: 0.0062        # counterbore for an M3 socket head (5.5 mm) [m]
screw_head_height: 0.0032          # counterbore depth [m]
insert_hole_diameter: 0.0040       # hole for an M3 x 5.7 heat-set insert (check your insert's data) [m]
insert_hole_depth: 0.0065          # [m]

# FSR pockets (Interlink FSR 402: 18.3 mm disc, 0.45 mm thick, tail to solder tabs).
fsr_diameter: 0.0183           # FSR disc diameter [m]
fsr_tail_width: 0.0076         # width of the FSR's tail [m]
fsr_pocket_depth: 0.0005       # pocket depth: the disc sits flush [m]
fsr_slot_distance: 0.020       # from the disc's centre down to the slot into the cable channel [m]
fsr_slot_height: 0.0035        # height of that slot [m]
fsr_translational_height: 0.025    # disc centre above I, on the +x face (index finger) [m]
fsr_rotational_height: 0.032       # disc centre above I, on the -x face (thumb) [m]

# Cable channel down the grip's axis, from the FSR slots to the Core2 tray.
cable_channel_diameter: 0.009  # fits a 2-pin 2.54 mm housing [m]

# Core2 tray below the grip: the Core2 (with an M5Stack BUS module under it) slides in from the
# front, a bezel holds it; a wiring bay above it takes the FSR leads and the BUS module's header.
core2_size: 0.054              # M5Stack Core2 footprint (square) [m]
core2_stack_depth: 0.029       # Core2 (16 mm incl. its bottom) + BUS module (13 mm) [m]
core2_body_depth: 0.016        # front part of the stack with the side ports (Core2 alone) [m]
core2_clearance: 0.0003        # gap per side around the Core2 [m]
tray_wall: 0.007               # side walls, thick enough for the bezel's inserts [m]
tray_back: 0.003               # back plate [m]
tray_top_wall: 0.006           # wall under the grip, holds the two tray screws [m]
tray_bottom_wall: 0.003        # [m]
wiring_bay_height: 0.010       # space above the Core2 for leads and the header [m]
tray_screw_offset: 0.011       # the two tray screws at +-this along y under the grip [m]
bezel_thickness: 0.0025        # [m]
bezel_overlap: 0.002           # bezel rim over the Core2's front edge [m]
port_slot_height: 0.024        # open slot in each side wall for USB-C / power button [m]
