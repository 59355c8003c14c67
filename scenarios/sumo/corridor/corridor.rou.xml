<?xml version="1.0" encoding="UTF-8"?>
<!-- Demand of the corridor: a busy arterial (west-east and east-west through traffic),
     lighter side streets crossing it at J1, J2, J3, and a few turning flows.
     Sorted by begin time, as SUMO requires. Rates in vehicles per hour. -->
<routes>
    <vType id="car" vClass="passenger" length="5.0" minGap="2.5" accel="2.6" decel="4.5" emergencyDecel="9.0" sigma="0.5" maxSpeed="20.0"/>

    <flow id="art_we"  type="car" begin="0" end="3600" vehsPerHour="800" from="W_J1" to="J3_E" departLane="best" departSpeed="max"/>
    <flow id="art_ew"  type="car" begin="0" end="3600" vehsPerHour="700" from="E_J3" to="J1_W" departLane="best" departSpeed="max"/>
    <flow id="side1_ns" type="car" begin="0" end="3600" vehsPerHour="150" from="N1_J1" to="J1_S1" departLane="best" departSpeed="max"/>
    <flow id="side1_sn" type="car" begin="0" end="3600" vehsPerHour="120" from="S1_J1" to="J1_N1" departLane="best" departSpeed="max"/>
    <flow id="side2_ns" type="car" begin="0" end="3600" vehsPerHour="200" from="N2_J2" to="J2_S2" departLane="best" departSpeed="max"/>
    <flow id="side2_sn" type="car" begin="0" end="3600" vehsPerHour="200" from="S2_J2" to="J2_N2" departLane="best" departSpeed="max"/>
    <flow id="side3_ns" type="car" begin="0" end="3600" vehsPerHour="120" from="N3_J3" to="J3_S3" departLane="best" departSpeed="max"/>
    <flow id="side3_sn" type="car" begin="0" end="3600" vehsPerHour="150" from="S3_J3" to="J3_N3" departLane="best" departSpeed="max"/>
    <flow id="turn_w_n2" type="car" begin="0" end="3600" vehsPerHour="80" from="W_J1" to="J2_N2" departLane="best" departSpeed="max"/>
    <flow id="turn_s1_e" type="car" begin="0" end="3600" vehsPerHour="80" from="S1_J1" to="J3_E" departLane="best" departSpeed="max"/>
    <flow id="turn_e_s3" type="car" begin="0" end="3600" vehsPerHour="80" from="E_J3" to="J3_S3" departLane="best" departSpeed="max"/>
</routes>
