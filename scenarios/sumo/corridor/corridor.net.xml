<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-15T16:42:53.177384+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="corridor.nod.xml"/>
        <edge-files value="corridor.edg.xml"/>
    </input>

    <output>
        <output-file value="/work/main/scenarios/sumo/corridor/corridor.net.xml"/>
    </output>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,150.00" convBoundary="0.00,0.00,900.00,300.00" origBoundary="0.00,-150.00,900.00,150.00" projParameter="!"/>

    <edge id=":E_0" function="internal">
        <lane id=":E_0_0" index="0" speed="3.65" length="4.67" shape="900.00,148.40 901.20,149.20 901.60,150.00 901.20,150.80 900.00,151.60"/>
    </edge>
    <edge id=":J1_0" function="internal">
        <lane id=":J1_0_0" index="0" speed="6.51" length="9.03" shape="198.40,160.40 198.05,157.95 197.00,156.20 195.25,155.15 192.80,154.80"/>
    </edge>
    <edge id=":J1_1" function="internal">
        <lane id=":J1_1_0" index="0" speed="11.11" length="20.80" shape="198.40,160.40 198.40,139.60"/>
    </edge>
    <edge id=":J1_2" function="internal">
        <lane id=":J1_2_0" index="0" speed="8.67" length="5.56" shape="198.40,160.40 198.95,155.15 199.06,154.89"/>
    </edge>
    <edge id=":J1_3" function="internal">
        <lane id=":J1_3_0" index="0" speed="3.65" length="1.44" shape="198.40,160.40 199.20,159.20"/>
    </edge>
    <edge id=":J1_18" function="internal">
        <lane id=":J1_18_0" index="0" speed="8.67" length="11.29" shape="199.06,154.89 200.60,151.40 203.35,149.15 207.20,148.40"/>
    </edge>
    <edge id=":J1_19" function="internal">
        <lane id=":J1_19_0" index="0" speed="3.65" length="3.23" shape="199.20,159.20 200.00,158.80 200.80,159.20 201.60,160.40"/>
    </edge>
    <edge id=":J1_4" function="internal">
        <lane id=":J1_4_0" index="0" speed="6.51" length="9.03" shape="207.20,154.80 204.75,155.15 203.00,156.20 201.95,157.95 201.60,160.40"/>
    </edge>
    <edge id=":J1_5" function="internal">
        <lane id=":J1_5_0" index="0" speed="16.67" length="14.40" shape="207.20,154.80 192.80,154.80"/>
        <lane id=":J1_5_1" index="1" speed="16.67" length="14.40" shape="207.20,151.60 192.80,151.60"/>
    </edge>
    <edge id=":J1_7" function="internal">
        <lane id=":J1_7_0" index="0" speed="8.67" length="3.71" shape="207.20,151.60 203.56,150.89"/>
    </edge>
    <edge id=":J1_8" function="internal">
        <lane id=":J1_8_0" index="0" speed="3.65" length="1.44" shape="207.20,151.60 206.00,150.80"/>
    </edge>
    <edge id=":J1_20" function="internal">
        <lane id=":J1_20_0" index="0" speed="8.67" length="13.14" shape="203.56,150.89 203.35,150.85 200.60,148.60 198.95,144.85 198.40,139.60"/>
    </edge>
    <edge id=":J1_21" function="internal">
        <lane id=":J1_21_0" index="0" speed="3.65" length="3.23" shape="206.00,150.80 205.60,150.00 206.00,149.20 207.20,148.40"/>
    </edge>
    <edge id=":J1_9" function="internal">
        <lane id=":J1_9_0" index="0" speed="6.51" length="9.03" shape="201.60,139.60 201.95,142.05 203.00,143.80 204.75,144.85 207.20,145.20"/>
    </edge>
    <edge id=":J1_10" function="internal">
        <lane id=":J1_10_0" index="0" speed="11.11" length="20.80" shape="201.60,139.60 201.60,160.40"/>
    </edge>
    <edge id=":J1_11" function="internal">
        <lane id=":J1_11_0" index="0" speed="8.67" length="5.56" shape="201.60,139.60 201.05,144.85 200.94,145.11"/>
    </edge>
    <edge id=":J1_12" function="internal">
        <lane id=":J1_12_0" index="0" speed="3.65" length="1.44" shape="201.60,139.60 200.80,140.80"/>
    </edge>
    <edge id=":J1_22" function="internal">
        <lane id=":J1_22_0" index="0" speed="8.67" length="11.29" shape="200.94,145.11 199.40,148.60 196.65,150.85 192.80,151.60"/>
    </edge>
    <edge id=":J1_23" function="internal">
        <lane id=":J1_23_0" index="0" speed="3.65" length="3.23" shape="200.80,140.80 200.00,141.20 199.20,140.80 198.40,139.60"/>
    </edge>
    <edge id=":J1_13" function="internal">
        <lane id=":J1_13_0" index="0" speed="6.51" length="9.03" shape="192.80,145.20 195.25,144.85 197.00,143.80 198.05,142.05 198.40,139.60"/>
    </edge>
    <edge id=":J1_14" function="internal">
        <lane id=":J1_14_0" index="0" speed="16.67" length="14.40" shape="192.80,145.20 207.20,145.20"/>
        <lane id=":J1_14_1" index="1" speed="16.67" length="14.40" shape="192.80,148.40 207.20,148.40"/>
    </edge>
    <edge id=":J1_16" function="internal">
        <lane id=":J1_16_0" index="0" speed="8.67" length="3.71" shape="192.80,148.40 196.44,149.11"/>
    </edge>
    <edge id=":J1_17" function="internal">
        <lane id=":J1_17_0" index="0" speed="3.65" length="1.44" shape="192.80,148.40 194.00,149.20"/>
    </edge>
    <edge id=":J1_24" function="internal">
        <lane id=":J1_24_0" index="0" speed="8.67" length="13.14" shape="196.44,149.11 196.65,149.15 199.40,151.40 201.05,155.15 201.60,160.40"/>
    </edge>
    <edge id=":J1_25" function="internal">
        <lane id=":J1_25_0" index="0" speed="3.65" length="3.23" shape="194.00,149.20 194.40,150.00 194.00,150.80 192.80,151.60"/>
    </edge>
    <edge id=":J2_0" function="internal">
        <lane id=":J2_0_0" index="0" speed="6.51" length="9.03" shape="448.40,160.40 448.05,157.95 447.00,156.20 445.25,155.15 442.80,154.80"/>
    </edge>
    <edge id=":J2_1" function="internal">
        <lane id=":J2_1_0" index="0" speed="11.11" length="20.80" shape="448.40,160.40 448.40,139.60"/>
    </edge>
    <edge id=":J2_2" function="internal">
        <lane id=":J2_2_0" index="0" speed="8.67" length="5.56" shape="448.40,160.40 448.95,155.15 449.06,154.89"/>
    </edge>
    <edge id=":J2_3" function="internal">
        <lane id=":J2_3_0" index="0" speed="3.65" length="1.44" shape="448.40,160.40 449.20,159.20"/>
    </edge>
    <edge id=":J2_18" function="internal">
        <lane id=":J2_18_0" index="0" speed="8.67" length="11.29" shape="449.06,154.89 450.60,151.40 453.35,149.15 457.20,148.40"/>
    </edge>
    <edge id=":J2_19" function="internal">
        <lane id=":J2_19_0" index="0" speed="3.65" length="3.23" shape="449.20,159.20 450.00,158.80 450.80,159.20 451.60,160.40"/>
    </edge>
    <edge id=":J2_4" function="internal">
        <lane id=":J2_4_0" index="0" speed="6.51" length="9.03" shape="457.20,154.80 454.75,155.15 453.00,156.20 451.95,157.95 451.60,160.40"/>
    </edge>
    <edge id=":J2_5" function="internal">
        <lane id=":J2_5_0" index="0" speed="16.67" length="14.40" shape="457.20,154.80 442.80,154.80"/>
        <lane id=":J2_5_1" index="1" speed="16.67" length="14.40" shape="457.20,151.60 442.80,151.60"/>
    </edge>
    <edge id=":J2_7" function="internal">
        <lane id=":J2_7_0" index="0" speed="8.67" length="3.71" shape="457.20,151.60 453.56,150.89"/>
    </edge>
    <edge id=":J2_8" function="internal">
        <lane id=":J2_8_0" index="0" speed="3.65" length="1.44" shape="457.20,151.60 456.00,150.80"/>
    </edge>
    <edge id=":J2_20" function="internal">
        <lane id=":J2_20_0" index="0" speed="8.67" length="13.14" shape="453.56,150.89 453.35,150.85 450.60,148.60 448.95,144.85 448.40,139.60"/>
    </edge>
    <edge id=":J2_21" function="internal">
        <lane id=":J2_21_0" index="0" speed="3.65" length="3.23" shape="456.00,150.80 455.60,150.00 456.00,149.20 457.20,148.40"/>
    </edge>
    <edge id=":J2_9" function="internal">
        <lane id=":J2_9_0" index="0" speed="6.51" length="9.03" shape="451.60,139.60 451.95,142.05 453.00,143.80 454.75,144.85 457.20,145.20"/>
    </edge>
    <edge id=":J2_10" function="internal">
        <lane id=":J2_10_0" index="0" speed="11.11" length="20.80" shape="451.60,139.60 451.60,160.40"/>
    </edge>
    <edge id=":J2_11" function="internal">
        <lane id=":J2_11_0" index="0" speed="8.67" length="5.56" shape="451.60,139.60 451.05,144.85 450.94,145.11"/>
    </edge>
    <edge id=":J2_12" function="internal">
        <lane id=":J2_12_0" index="0" speed="3.65" length="1.44" shape="451.60,139.60 450.80,140.80"/>
    </edge>
    <edge id=":J2_22" function="internal">
        <lane id=":J2_22_0" index="0" speed="8.67" length="11.29" shape="450.94,145.11 449.40,148.60 446.65,150.85 442.80,151.60"/>
    </edge>
    <edge id=":J2_23" function="internal">
        <lane id=":J2_23_0" index="0" speed="3.65" length="3.23" shape="450.80,140.80 450.00,141.20 449.20,140.80 448.40,139.60"/>
    </edge>
    <edge id=":J2_13" function="internal">
        <lane id=":J2_13_0" index="0" speed="6.51" length="9.03" shape="442.80,145.20 445.25,144.85 447.00,143.80 448.05,142.05 448.40,139.60"/>
    </edge>
    <edge id=":J2_14" function="internal">
        <lane id=":J2_14_0" index="0" speed="16.67" length="14.40" shape="442.80,145.20 457.20,145.20"/>
        <lane id=":J2_14_1" index="1" speed="16.67" length="14.40" shape="442.80,148.40 457.20,148.40"/>
    </edge>
    <edge id=":J2_16" function="internal">
        <lane id=":J2_16_0" index="0" speed="8.67" length="3.71" shape="442.80,148.40 446.44,149.11"/>
    </edge>
    <edge id=":J2_17" function="internal">
        <lane id=":J2_17_0" index="0" speed="3.65" length="1.44" shape="442.80,148.40 444.00,149.20"/>
    </edge>
    <edge id=":J2_24" function="internal">
        <lane id=":J2_24_0" index="0" speed="8.67" length="13.14" shape="446.44,149.11 446.65,149.15 449.40,151.40 451.05,155.15 451.60,160.40"/>
    </edge>
    <edge id=":J2_25" function="internal">
        <lane id=":J2_25_0" index="0" speed="3.65" length="3.23" shape="444.00,149.20 444.40,150.00 444.00,150.80 442.80,151.60"/>
    </edge>
    <edge id=":J3_0" function="internal">
        <lane id=":J3_0_0" index="0" speed="6.51" length="9.03" shape="698.40,160.40 698.05,157.95 697.00,156.20 695.25,155.15 692.80,154.80"/>
    </edge>
    <edge id=":J3_1" function="internal">
        <lane id=":J3_1_0" index="0" speed="11.11" length="20.80" shape="698.40,160.40 698.40,139.60"/>
    </edge>
    <edge id=":J3_2" function="internal">
        <lane id=":J3_2_0" index="0" speed="8.67" length="5.56" shape="698.40,160.40 698.95,155.15 699.06,154.89"/>
    </edge>
    <edge id=":J3_3" function="internal">
        <lane id=":J3_3_0" index="0" speed="3.65" length="1.44" shape="698.40,160.40 699.20,159.20"/>
    </edge>
    <edge id=":J3_18" function="internal">
        <lane id=":J3_18_0" index="0" speed="8.67" length="11.29" shape="699.06,154.89 700.60,151.40 703.35,149.15 707.20,148.40"/>
    </edge>
    <edge id=":J3_19" function="internal">
        <lane id=":J3_19_0" index="0" speed="3.65" length="3.23" shape="699.20,159.20 700.00,158.80 700.80,159.20 701.60,160.40"/>
    </edge>
    <edge id=":J3_4" function="internal">
        <lane id=":J3_4_0" index="0" speed="6.51" length="9.03" shape="707.20,154.80 704.75,155.15 703.00,156.20 701.95,157.95 701.60,160.40"/>
    </edge>
    <edge id=":J3_5" function="internal">
        <lane id=":J3_5_0" index="0" speed="16.67" length="14.40" shape="707.20,154.80 692.80,154.80"/>
        <lane id=":J3_5_1" index="1" speed="16.67" length="14.40" shape="707.20,151.60 692.80,151.60"/>
    </edge>
    <edge id=":J3_7" function="internal">
        <lane id=":J3_7_0" index="0" speed="8.67" length="3.71" shape="707.20,151.60 703.56,150.89"/>
    </edge>
    <edge id=":J3_8" function="internal">
        <lane id=":J3_8_0" index="0" speed="3.65" length="1.44" shape="707.20,151.60 706.00,150.80"/>
    </edge>
    <edge id=":J3_20" function="internal">
        <lane id=":J3_20_0" index="0" speed="8.67" length="13.14" shape="703.56,150.89 703.35,150.85 700.60,148.60 698.95,144.85 698.40,139.60"/>
    </edge>
    <edge id=":J3_21" function="internal">
        <lane id=":J3_21_0" index="0" speed="3.65" length="3.23" shape="706.00,150.80 705.60,150.00 706.00,149.20 707.20,148.40"/>
    </edge>
    <edge id=":J3_9" function="internal">
        <lane id=":J3_9_0" index="0" speed="6.51" length="9.03" shape="701.60,139.60 701.95,142.05 703.00,143.80 704.75,144.85 707.20,145.20"/>
    </edge>
    <edge id=":J3_10" function="internal">
        <lane id=":J3_10_0" index="0" speed="11.11" length="20.80" shape="701.60,139.60 701.60,160.40"/>
    </edge>
    <edge id=":J3_11" function="internal">
        <lane id=":J3_11_0" index="0" speed="8.67" length="5.56" shape="701.60,139.60 701.05,144.85 700.94,145.11"/>
    </edge>
    <edge id=":J3_12" function="internal">
        <lane id=":J3_12_0" index="0" speed="3.65" length="1.44" shape="701.60,139.60 700.80,140.80"/>
    </edge>
    <edge id=":J3_22" function="internal">
        <lane id=":J3_22_0" index="0" speed="8.67" length="11.29" shape="700.94,145.11 699.40,148.60 696.65,150.85 692.80,151.60"/>
    </edge>
    <edge id=":J3_23" function="internal">
        <lane id=":J3_23_0" index="0" speed="3.65" length="3.23" shape="700.80,140.80 700.00,141.20 699.20,140.80 698.40,139.60"/>
    </edge>
    <edge id=":J3_13" function="internal">
        <lane id=":J3_13_0" index="0" speed="6.51" length="9.03" shape="692.80,145.20 695.25,144.85 697.00,143.80 698.05,142.05 698.40,139.60"/>
    </edge>
    <edge id=":J3_14" function="internal">
        <lane id=":J3_14_0" index="0" speed="16.67" length="14.40" shape="692.80,145.20 707.20,145.20"/>
        <lane id=":J3_14_1" index="1" speed="16.67" length="14.40" shape="692.80,148.40 707.20,148.40"/>
    </edge>
    <edge id=":J3_16" function="internal">
        <lane id=":J3_16_0" index="0" speed="8.67" length="3.71" shape="692.80,148.40 696.44,149.11"/>
    </edge>
    <edge id=":J3_17" function="internal">
        <lane id=":J3_17_0" index="0" speed="3.65" length="1.44" shape="692.80,148.40 694.00,149.20"/>
    </edge>
    <edge id=":J3_24" function="internal">
        <lane id=":J3_24_0" index="0" speed="8.67" length="13.14" shape="696.44,149.11 696.65,149.15 699.40,151.40 701.05,155.15 701.60,160.40"/>
    </edge>
    <edge id=":J3_25" function="internal">
        <lane id=":J3_25_0" index="0" speed="3.65" length="3.23" shape="694.00,149.20 694.40,150.00 694.00,150.80 692.80,151.60"/>
    </edge>
    <edge id=":N1_0" function="internal">
        <lane id=":N1_0_0" index="0" speed="3.65" length="4.67" shape="201.60,300.00 200.80,301.20 200.00,301.60 199.20,301.20 198.40,300.00"/>
    </edge>
    <edge id=":N2_0" function="internal">
        <lane id=":N2_0_0" index="0" speed="3.65" length="4.67" shape="451.60,300.00 450.80,301.20 450.00,301.60 449.20,301.20 448.40,300.00"/>
    </edge>
    <edge id=":N3_0" function="internal">
        <lane id=":N3_0_0" index="0" speed="3.65" length="4.67" shape="701.60,300.00 700.80,301.20 700.00,301.60 699.20,301.20 698.40,300.00"/>
    </edge>
    <edge id=":S1_0" function="internal">
        <lane id=":S1_0_0" index="0" speed="3.65" length="4.67" shape="198.40,0.00 199.20,-1.20 200.00,-1.60 200.80,-1.20 201.60,0.00"/>
    </edge>
    <edge id=":S2_0" function="internal">
        <lane id=":S2_0_0" index="0" speed="3.65" length="4.67" shape="448.40,0.00 449.20,-1.20 450.00,-1.60 450.80,-1.20 451.60,0.00"/>
    </edge>
    <edge id=":S3_0" function="internal">
        <lane id=":S3_0_0" index="0" speed="3.65" length="4.67" shape="698.40,0.00 699.20,-1.20 700.00,-1.60 700.80,-1.20 701.60,0.00"/>
    </edge>
    <edge id=":W_0" function="internal">
        <lane id=":W_0_0" index="0" speed="3.65" length="4.67" shape="0.00,151.60 -1.20,150.80 -1.60,150.00 -1.20,149.20 0.00,148.40"/>
    </edge>

    <edge id="E_J3" from="E" to="J3" priority="-1">
        <lane id="E_J3_0" index="0" speed="16.67" length="192.80" shape="900.00,154.80 707.20,154.80"/>
        <lane id="E_J3_1" index="1" speed="16.67" length="192.80" shape="900.00,151.60 707.20,151.60"/>
    </edge>
    <edge id="J1_J2" from="J1" to="J2" priority="-1">
        <lane id="J1_J2_0" index="0" speed="16.67" length="235.60" shape="207.20,145.20 442.80,145.20"/>
        <lane id="J1_J2_1" index="1" speed="16.67" length="235.60" shape="207.20,148.40 442.80,148.40"/>
    </edge>
    <edge id="J1_N1" from="J1" to="N1" priority="-1">
        <lane id="J1_N1_0" index="0" speed="11.11" length="139.60" shape="201.60,160.40 201.60,300.00"/>
    </edge>
    <edge id="J1_S1" from="J1" to="S1" priority="-1">
        <lane id="J1_S1_0" index="0" speed="11.11" length="139.60" shape="198.40,139.60 198.40,0.00"/>
    </edge>
    <edge id="J1_W" from="J1" to="W" priority="-1">
        <lane id="J1_W_0" index="0" speed="16.67" length="192.80" shape="192.80,154.80 0.00,154.80"/>
        <lane id="J1_W_1" index="1" speed="16.67" length="192.80" shape="192.80,151.60 0.00,151.60"/>
    </edge>
    <edge id="J2_J1" from="J2" to="J1" priority="-1">
        <lane id="J2_J1_0" index="0" speed="16.67" length="235.60" shape="442.80,154.80 207.20,154.80"/>
        <lane id="J2_J1_1" index="1" speed="16.67" length="235.60" shape="442.80,151.60 207.20,151.60"/>
    </edge>
    <edge id="J2_J3" from="J2" to="J3" priority="-1">
        <lane id="J2_J3_0" index="0" speed="16.67" length="235.60" shape="457.20,145.20 692.80,145.20"/>
        <lane id="J2_J3_1" index="1" speed="16.67" length="235.60" shape="457.20,148.40 692.80,148.40"/>
    </edge>
    <edge id="J2_N2" from="J2" to="N2" priority="-1">
        <lane id="J2_N2_0" index="0" speed="11.11" length="139.60" shape="451.60,160.40 451.60,300.00"/>
    </edge>
    <edge id="J2_S2" from="J2" to="S2" priority="-1">
        <lane id="J2_S2_0" index="0" speed="11.11" length="139.60" shape="448.40,139.60 448.40,0.00"/>
    </edge>
    <edge id="J3_E" from="J3" to="E" priority="-1">
        <lane id="J3_E_0" index="0" speed="16.67" length="192.80" shape="707.20,145.20 900.00,145.20"/>
        <lane id="J3_E_1" index="1" speed="16.67" length="192.80" shape="707.20,148.40 900.00,148.40"/>
    </edge>
    <edge id="J3_J2" from="J3" to="J2" priority="-1">
        <lane id="J3_J2_0" index="0" speed="16.67" length="235.60" shape="692.80,154.80 457.20,154.80"/>
        <lane id="J3_J2_1" index="1" speed="16.67" length="235.60" shape="692.80,151.60 457.20,151.60"/>
    </edge>
    <edge id="J3_N3" from="J3" to="N3" priority="-1">
        <lane id="J3_N3_0" index="0" speed="11.11" length="139.60" shape="701.60,160.40 701.60,300.00"/>
    </edge>
    <edge id="J3_S3" from="J3" to="S3" priority="-1">
        <lane id="J3_S3_0" index="0" speed="11.11" length="139.60" shape="698.40,139.60 698.40,0.00"/>
    </edge>
    <edge id="N1_J1" from="N1" to="J1" priority="-1">
        <lane id="N1_J1_0" index="0" speed="11.11" length="139.60" shape="198.40,300.00 198.40,160.40"/>
    </edge>
    <edge id="N2_J2" from="N2" to="J2" priority="-1">
        <lane id="N2_J2_0" index="0" speed="11.11" length="139.60" shape="448.40,300.00 448.40,160.40"/>
    </edge>
    <edge id="N3_J3" from="N3" to="J3" priority="-1">
        <lane id="N3_J3_0" index="0" speed="11.11" length="139.60" shape="698.40,300.00 698.40,160.40"/>
    </edge>
    <edge id="S1_J1" from="S1" to="J1" priority="-1">
        <lane id="S1_J1_0" index="0" speed="11.11" length="139.60" shape="201.60,0.00 201.60,139.60"/>
    </edge>
    <edge id="S2_J2" from="S2" to="J2" priority="-1">
        <lane id="S2_J2_0" index="0" speed="11.11" length="139.60" shape="451.60,0.00 451.60,139.60"/>
    </edge>
    <edge id="S3_J3" from="S3" to="J3" priority="-1">
        <lane id="S3_J3_0" index="0" speed="11.11" length="139.60" shape="701.60,0.00 701.60,139.60"/>
    </edge>
    <edge id="W_J1" from="W" to="J1" priority="-1">
        <lane id="W_J1_0" index="0" speed="16.67" length="192.80" shape="0.00,145.20 192.80,145.20"/>
        <lane id="W_J1_1" index="1" speed="16.67" length="192.80" shape="0.00,148.40 192.80,148.40"/>
    </edge>

    <tlLogic id="J1" type="static" programID="0" offset="0">
        <phase duration="41" state="rrrrGGGggrrrrGGGgg"/>
        <phase duration="4"  state="rrrryyyyyrrrryyyyy"/>
        <phase duration="41" state="GGggrrrrrGGggrrrrr"/>
        <phase duration="4"  state="yyyyrrrrryyyyrrrrr"/>
    </tlLogic>
    <tlLogic id="J2" type="static" programID="0" offset="0">
        <phase duration="41" state="rrrrGGGggrrrrGGGgg"/>
        <phase duration="4"  state="rrrryyyyyrrrryyyyy"/>
        <phase duration="41" state="GGggrrrrrGGggrrrrr"/>
        <phase duration="4"  state="yyyyrrrrryyyyrrrrr"/>
    </tlLogic>
    <tlLogic id="J3" type="static" programID="0" offset="0">
        <phase duration="41" state="rrrrGGGggrrrrGGGgg"/>
        <phase duration="4"  state="rrrryyyyyrrrryyyyy"/>
        <phase duration="41" state="GGggrrrrrGGggrrrrr"/>
        <phase duration="4"  state="yyyyrrrrryyyyrrrrr"/>
    </tlLogic>

    <junction id="E" type="priority" x="900.00" y="150.00" incLanes="J3_E_0 J3_E_1" intLanes=":E_0_0" shape="900.00,150.00 900.00,143.60 900.00,150.00">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>
    <junction id="J1" type="traffic_light" x="200.00" y="150.00" incLanes="N1_J1_0 J2_J1_0 J2_J1_1 S1_J1_0 W_J1_0 W_J1_1" intLanes=":J1_0_0 :J1_1_0 :J1_18_0 :J1_19_0 :J1_4_0 :J1_5_0 :J1_5_1 :J1_20_0 :J1_21_0 :J1_9_0 :J1_10_0 :J1_22_0 :J1_23_0 :J1_13_0 :J1_14_0 :J1_14_1 :J1_24_0 :J1_25_0" shape="196.80,160.40 203.20,160.40 203.64,158.18 204.20,157.40 204.98,156.84 205.98,156.51 207.20,156.40 207.20,143.60 204.98,143.16 204.20,142.60 203.64,141.82 203.31,140.82 203.20,139.60 196.80,139.60 196.36,141.82 195.80,142.60 195.02,143.16 194.02,143.49 192.80,143.60 192.80,156.40 195.02,156.84 195.80,157.40 196.36,158.18 196.69,159.18">
        <request index="0"  response="000000000001100000" foes="000000000001100000" cont="0"/>
        <request index="1"  response="011110000011100000" foes="011111100011100000" cont="0"/>
        <request index="2"  response="011100010011100000" foes="011100010111100000" cont="1"/>
        <request index="3"  response="010000010000010000" foes="010000010000010000" cont="1"/>
        <request index="4"  response="000000000000000000" foes="010000010000001000" cont="0"/>
        <request index="5"  response="000000000000000100" foes="110000110000000111" cont="0"/>
        <request index="6"  response="000000100000000100" foes="110000110000000111" cont="0"/>
        <request index="7"  response="001110100000000100" foes="001111110000000110" cont="1"/>
        <request index="8"  response="001100000000000100" foes="001100000000000100" cont="1"/>
        <request index="9"  response="001100000000000000" foes="001100000000000000" cont="0"/>
        <request index="10" response="011100000011110000" foes="011100000011111100" cont="0"/>
        <request index="11" response="011100000011100010" foes="111100000011100010" cont="1"/>
        <request index="12" response="000010000010000010" foes="000010000010000010" cont="1"/>
        <request index="13" response="000000000000000000" foes="000001000010000010" cont="0"/>
        <request index="14" response="000000100000000000" foes="000000111110000110" cont="0"/>
        <request index="15" response="000000100000000100" foes="000000111110000110" cont="0"/>
        <request index="16" response="000000100001110100" foes="000000110001111110" cont="1"/>
        <request index="17" response="000000100001100000" foes="000000100001100000" cont="1"/>
    </junction>
    <junction id="J2" type="traffic_light" x="450.00" y="150.00" incLanes="N2_J2_0 J3_J2_0 J3_J2_1 S2_J2_0 J1_J2_0 J1_J2_1" intLanes=":J2_0_0 :J2_1_0 :J2_18_0 :J2_19_0 :J2_4_0 :J2_5_0 :J2_5_1 :J2_20_0 :J2_21_0 :J2_9_0 :J2_10_0 :J2_22_0 :J2_23_0 :J2_13_0 :J2_14_0 :J2_14_1 :J2_24_0 :J2_25_0" shape="446.80,160.40 453.20,160.40 453.64,158.18 454.20,157.40 454.98,156.84 455.98,156.51 457.20,156.40 457.20,143.60 454.98,143.16 454.20,142.60 453.64,141.82 453.31,140.82 453.20,139.60 446.80,139.60 446.36,141.82 445.80,142.60 445.02,143.16 444.02,143.49 442.80,143.60 442.80,156.40 445.02,156.84 445.80,157.40 446.36,158.18 446.69,159.18">
        <request index="0"  response="000000000001100000" foes="000000000001100000" cont="0"/>
        <request index="1"  response="011110000011100000" foes="011111100011100000" cont="0"/>
        <request index="2"  response="011100010011100000" foes="011100010111100000" cont="1"/>
        <request index="3"  response="010000010000010000" foes="010000010000010000" cont="1"/>
        <request index="4"  response="000000000000000000" foes="010000010000001000" cont="0"/>
        <request index="5"  response="000000000000000100" foes="110000110000000111" cont="0"/>
        <request index="6"  response="000000100000000100" foes="110000110000000111" cont="0"/>
        <request index="7"  response="001110100000000100" foes="001111110000000110" cont="1"/>
        <request index="8"  response="001100000000000100" foes="001100000000000100" cont="1"/>
        <request index="9"  response="001100000000000000" foes="001100000000000000" cont="0"/>
        <request index="10" response="011100000011110000" foes="011100000011111100" cont="0"/>
        <request index="11" response="011100000011100010" foes="111100000011100010" cont="1"/>
        <request index="12" response="000010000010000010" foes="000010000010000010" cont="1"/>
        <request index="13" response="000000000000000000" foes="000001000010000010" cont="0"/>
        <request index="14" response="000000100000000000" foes="000000111110000110" cont="0"/>
        <request index="15" response="000000100000000100" foes="000000111110000110" cont="0"/>
        <request index="16" response="000000100001110100" foes="000000110001111110" cont="1"/>
        <request index="17" response="000000100001100000" foes="000000100001100000" cont="1"/>
    </junction>
    <junction id="J3" type="traffic_light" x="700.00" y="150.00" incLanes="N3_J3_0 E_J3_0 E_J3_1 S3_J3_0 J2_J3_0 J2_J3_1" intLanes=":J3_0_0 :J3_1_0 :J3_18_0 :J3_19_0 :J3_4_0 :J3_5_0 :J3_5_1 :J3_20_0 :J3_21_0 :J3_9_0 :J3_10_0 :J3_22_0 :J3_23_0 :J3_13_0 :J3_14_0 :J3_14_1 :J3_24_0 :J3_25_0" shape="696.80,160.40 703.20,160.40 703.64,158.18 704.20,157.40 704.98,156.84 705.98,156.51 707.20,156.40 707.20,143.60 704.98,143.16 704.20,142.60 703.64,141.82 703.31,140.82 703.20,139.60 696.80,139.60 696.36,141.82 695.80,142.60 695.02,143.16 694.02,143.49 692.80,143.60 692.80,156.40 695.02,156.84 695.80,157.40 696.36,158.18 696.69,159.18">
        <request index="0"  response="000000000001100000" foes="000000000001100000" cont="0"/>
        <request index="1"  response="011110000011100000" foes="011111100011100000" cont="0"/>
        <request index="2"  response="011100010011100000" foes="011100010111100000" cont="1"/>
        <request index="3"  response="010000010000010000" foes="010000010000010000" cont="1"/>
        <request index="4"  response="000000000000000000" foes="010000010000001000" cont="0"/>
        <request index="5"  response="000000000000000100" foes="110000110000000111" cont="0"/>
        <request index="6"  response="000000100000000100" foes="110000110000000111" cont="0"/>
        <request index="7"  response="001110100000000100" foes="001111110000000110" cont="1"/>
        <request index="8"  response="001100000000000100" foes="001100000000000100" cont="1"/>
        <request index="9"  response="001100000000000000" foes="001100000000000000" cont="0"/>
        <request index="10" response="011100000011110000" foes="011100000011111100" cont="0"/>
        <request index="11" response="011100000011100010" foes="111100000011100010" cont="1"/>
        <request index="12" response="000010000010000010" foes="000010000010000010" cont="1"/>
        <request index="13" response="000000000000000000" foes="000001000010000010" cont="0"/>
        <request index="14" response="000000100000000000" foes="000000111110000110" cont="0"/>
        <request index="15" response="000000100000000100" foes="000000111110000110" cont="0"/>
        <request index="16" response="000000100001110100" foes="000000110001111110" cont="1"/>
        <request index="17" response="000000100001100000" foes="000000100001100000" cont="1"/>
    </junction>
    <junction id="N1" type="priority" x="200.00" y="300.00" incLanes="J1_N1_0" intLanes=":N1_0_0" shape="200.00,300.00 203.20,300.00 200.00,300.00">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>
    <junction id="N2" type="priority" x="450.00" y="300.00" incLanes="J2_N2_0" intLanes=":N2_0_0" shape="450.00,300.00 453.20,300.00 450.00,300.00">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>
    <junction id="N3" type="priority" x="700.00" y="300.00" incLanes="J3_N3_0" intLanes=":N3_0_0" shape="700.00,300.00 703.20,300.00 700.00,300.00">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>
    <junction id="S1" type="priority" x="200.00" y="0.00" incLanes="J1_S1_0" intLanes=":S1_0_0" shape="200.00,0.00 196.80,0.00 200.00,0.00">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>
    <junction id="S2" type="priority" x="450.00" y="0.00" incLanes="J2_S2_0" intLanes=":S2_0_0" shape="450.00,0.00 446.80,0.00 450.00,0.00">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>
    <junction id="S3" type="priority" x="700.00" y="0.00" incLanes="J3_S3_0" intLanes=":S3_0_0" shape="700.00,0.00 696.80,0.00 700.00,0.00">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>
    <junction id="W" type="priority" x="0.00" y="150.00" incLanes="J1_W_0 J1_W_1" intLanes=":W_0_0" shape="0.00,150.00 0.00,156.40 0.00,150.00">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>

    <junction id=":J1_18_0" type="internal" x="199.06" y="154.89" incLanes=":J1_2_0 S1_J1_0" intLanes=":J1_5_0 :J1_5_1 :J1_7_0 :J1_8_0 :J1_9_0 :J1_10_0 :J1_14_0 :J1_14_1 :J1_16_0"/>
    <junction id=":J1_19_0" type="internal" x="199.20" y="159.20" incLanes=":J1_3_0 J2_J1_0 S1_J1_0 W_J1_1" intLanes=":J1_4_0 :J1_10_0 :J1_16_0"/>
    <junction id=":J1_20_0" type="internal" x="203.56" y="150.89" incLanes=":J1_7_0 W_J1_0 W_J1_1" intLanes=":J1_1_0 :J1_2_0 :J1_10_0 :J1_11_0 :J1_12_0 :J1_13_0 :J1_14_0 :J1_14_1"/>
    <junction id=":J1_21_0" type="internal" x="206.00" y="150.80" incLanes=":J1_8_0 N1_J1_0 S1_J1_0 W_J1_0 W_J1_1" intLanes=":J1_2_0 :J1_9_0 :J1_14_0 :J1_14_1"/>
    <junction id=":J1_22_0" type="internal" x="200.94" y="145.11" incLanes=":J1_11_0 N1_J1_0" intLanes=":J1_0_0 :J1_1_0 :J1_5_0 :J1_5_1 :J1_7_0 :J1_14_0 :J1_14_1 :J1_16_0 :J1_17_0"/>
    <junction id=":J1_23_0" type="internal" x="200.80" y="140.80" incLanes=":J1_12_0 J2_J1_1 N1_J1_0 W_J1_0" intLanes=":J1_1_0 :J1_7_0 :J1_13_0"/>
    <junction id=":J1_24_0" type="internal" x="196.44" y="149.11" incLanes=":J1_16_0 J2_J1_0 J2_J1_1" intLanes=":J1_1_0 :J1_2_0 :J1_3_0 :J1_4_0 :J1_5_0 :J1_5_1 :J1_10_0 :J1_11_0"/>
    <junction id=":J1_25_0" type="internal" x="194.00" y="149.20" incLanes=":J1_17_0 J2_J1_0 J2_J1_1 N1_J1_0 S1_J1_0" intLanes=":J1_0_0 :J1_5_0 :J1_5_1 :J1_11_0"/>
    <junction id=":J2_18_0" type="internal" x="449.06" y="154.89" incLanes=":J2_2_0 S2_J2_0" intLanes=":J2_5_0 :J2_5_1 :J2_7_0 :J2_8_0 :J2_9_0 :J2_10_0 :J2_14_0 :J2_14_1 :J2_16_0"/>
    <junction id=":J2_19_0" type="internal" x="449.20" y="159.20" incLanes=":J2_3_0 J1_J2_1 J3_J2_0 S2_J2_0" intLanes=":J2_4_0 :J2_10_0 :J2_16_0"/>
    <junction id=":J2_20_0" type="internal" x="453.56" y="150.89" incLanes=":J2_7_0 J1_J2_0 J1_J2_1" intLanes=":J2_1_0 :J2_2_0 :J2_10_0 :J2_11_0 :J2_12_0 :J2_13_0 :J2_14_0 :J2_14_1"/>
    <junction id=":J2_21_0" type="internal" x="456.00" y="150.80" incLanes=":J2_8_0 J1_J2_0 J1_J2_1 N2_J2_0 S2_J2_0" intLanes=":J2_2_0 :J2_9_0 :J2_14_0 :J2_14_1"/>
    <junction id=":J2_22_0" type="internal" x="450.94" y="145.11" incLanes=":J2_11_0 N2_J2_0" intLanes=":J2_0_0 :J2_1_0 :J2_5_0 :J2_5_1 :J2_7_0 :J2_14_0 :J2_14_1 :J2_16_0 :J2_17_0"/>
    <junction id=":J2_23_0" type="internal" x="450.80" y="140.80" incLanes=":J2_12_0 J1_J2_0 J3_J2_1 N2_J2_0" intLanes=":J2_1_0 :J2_7_0 :J2_13_0"/>
    <junction id=":J2_24_0" type="internal" x="446.44" y="149.11" incLanes=":J2_16_0 J3_J2_0 J3_J2_1" intLanes=":J2_1_0 :J2_2_0 :J2_3_0 :J2_4_0 :J2_5_0 :J2_5_1 :J2_10_0 :J2_11_0"/>
    <junction id=":J2_25_0" type="internal" x="444.00" y="149.20" incLanes=":J2_17_0 J3_J2_0 J3_J2_1 N2_J2_0 S2_J2_0" intLanes=":J2_0_0 :J2_5_0 :J2_5_1 :J2_11_0"/>
    <junction id=":J3_18_0" type="internal" x="699.06" y="154.89" incLanes=":J3_2_0 S3_J3_0" intLanes=":J3_5_0 :J3_5_1 :J3_7_0 :J3_8_0 :J3_9_0 :J3_10_0 :J3_14_0 :J3_14_1 :J3_16_0"/>
    <junction id=":J3_19_0" type="internal" x="699.20" y="159.20" incLanes=":J3_3_0 E_J3_0 J2_J3_1 S3_J3_0" intLanes=":J3_4_0 :J3_10_0 :J3_16_0"/>
    <junction id=":J3_20_0" type="internal" x="703.56" y="150.89" incLanes=":J3_7_0 J2_J3_0 J2_J3_1" intLanes=":J3_1_0 :J3_2_0 :J3_10_0 :J3_11_0 :J3_12_0 :J3_13_0 :J3_14_0 :J3_14_1"/>
    <junction id=":J3_21_0" type="internal" x="706.00" y="150.80" incLanes=":J3_8_0 J2_J3_0 J2_J3_1 N3_J3_0 S3_J3_0" intLanes=":J3_2_0 :J3_9_0 :J3_14_0 :J3_14_1"/>
    <junction id=":J3_22_0" type="internal" x="700.94" y="145.11" incLanes=":J3_11_0 N3_J3_0" intLanes=":J3_0_0 :J3_1_0 :J3_5_0 :J3_5_1 :J3_7_0 :J3_14_0 :J3_14_1 :J3_16_0 :J3_17_0"/>
    <junction id=":J3_23_0" type="internal" x="700.80" y="140.80" incLanes=":J3_12_0 E_J3_1 J2_J3_0 N3_J3_0" intLanes=":J3_1_0 :J3_7_0 :J3_13_0"/>
    <junction id=":J3_24_0" type="internal" x="696.44" y="149.11" incLanes=":J3_16_0 E_J3_0 E_J3_1" intLanes=":J3_1_0 :J3_2_0 :J3_3_0 :J3_4_0 :J3_5_0 :J3_5_1 :J3_10_0 :J3_11_0"/>
    <junction id=":J3_25_0" type="internal" x="694.00" y="149.20" incLanes=":J3_17_0 E_J3_0 E_J3_1 N3_J3_0 S3_J3_0" intLanes=":J3_0_0 :J3_5_0 :J3_5_1 :J3_11_0"/>

    <connection from="E_J3" to="J3_N3" fromLane="0" toLane="0" via=":J3_4_0" tl="J3" linkIndex="4" dir="r" state="O"/>
    <connection from="E_J3" to="J3_J2" fromLane="0" toLane="0" via=":J3_5_0" tl="J3" linkIndex="5" dir="s" state="O"/>
    <connection from="E_J3" to="J3_J2" fromLane="1" toLane="1" via=":J3_5_1" tl="J3" linkIndex="6" dir="s" state="O"/>
    <connection from="E_J3" to="J3_S3" fromLane="1" toLane="0" via=":J3_7_0" tl="J3" linkIndex="7" dir="l" state="o"/>
    <connection from="E_J3" to="J3_E" fromLane="1" toLane="1" via=":J3_8_0" tl="J3" linkIndex="8" dir="t" state="o"/>
    <connection from="J1_J2" to="J2_S2" fromLane="0" toLane="0" via=":J2_13_0" tl="J2" linkIndex="13" dir="r" state="O"/>
    <connection from="J1_J2" to="J2_J3" fromLane="0" toLane="0" via=":J2_14_0" tl="J2" linkIndex="14" dir="s" state="O"/>
    <connection from="J1_J2" to="J2_J3" fromLane="1" toLane="1" via=":J2_14_1" tl="J2" linkIndex="15" dir="s" state="O"/>
    <connection from="J1_J2" to="J2_N2" fromLane="1" toLane="0" via=":J2_16_0" tl="J2" linkIndex="16" dir="l" state="o"/>
    <connection from="J1_J2" to="J2_J1" fromLane="1" toLane="1" via=":J2_17_0" tl="J2" linkIndex="17" dir="t" state="o"/>
    <connection from="J1_N1" to="N1_J1" fromLane="0" toLane="0" via=":N1_0_0" dir="t" state="M"/>
    <connection from="J1_S1" to="S1_J1" fromLane="0" toLane="0" via=":S1_0_0" dir="t" state="M"/>
    <connection from="J1_W" to="W_J1" fromLane="1" toLane="1" via=":W_0_0" dir="t" state="M"/>
    <connection from="J2_J1" to="J1_N1" fromLane="0" toLane="0" via=":J1_4_0" tl="J1" linkIndex="4" dir="r" state="O"/>
    <connection from="J2_J1" to="J1_W" fromLane="0" toLane="0" via=":J1_5_0" tl="J1" linkIndex="5" dir="s" state="O"/>
    <connection from="J2_J1" to="J1_W" fromLane="1" toLane="1" via=":J1_5_1" tl="J1" linkIndex="6" dir="s" state="O"/>
    <connection from="J2_J1" to="J1_S1" fromLane="1" toLane="0" via=":J1_7_0" tl="J1" linkIndex="7" dir="l" state="o"/>
    <connection from="J2_J1" to="J1_J2" fromLane="1" toLane="1" via=":J1_8_0" tl="J1" linkIndex="8" dir="t" state="o"/>
    <connection from="J2_J3" to="J3_S3" fromLane="0" toLane="0" via=":J3_13_0" tl="J3" linkIndex="13" dir="r" state="O"/>
    <connection from="J2_J3" to="J3_E" fromLane="0" toLane="0" via=":J3_14_0" tl="J3" linkIndex="14" dir="s" state="O"/>
    <connection from="J2_J3" to="J3_E" fromLane="1" toLane="1" via=":J3_14_1" tl="J3" linkIndex="15" dir="s" state="O"/>
    <connection from="J2_J3" to="J3_N3" fromLane="1" toLane="0" via=":J3_16_0" tl="J3" linkIndex="16" dir="l" state="o"/>
    <connection from="J2_J3" to="J3_J2" fromLane="1" toLane="1" via=":J3_17_0" tl="J3" linkIndex="17" dir="t" state="o"/>
    <connection from="J2_N2" to="N2_J2" fromLane="0" toLane="0" via=":N2_0_0" dir="t" state="M"/>
    <connection from="J2_S2" to="S2_J2" fromLane="0" toLane="0" via=":S2_0_0" dir="t" state="M"/>
    <connection from="J3_E" to="E_J3" fromLane="1" toLane="1" via=":E_0_0" dir="t" state="M"/>
    <connection from="J3_J2" to="J2_N2" fromLane="0" toLane="0" via=":J2_4_0" tl="J2" linkIndex="4" dir="r" state="O"/>
    <connection from="J3_J2" to="J2_J1" fromLane="0" toLane="0" via=":J2_5_0" tl="J2" linkIndex="5" dir="s" state="O"/>
    <connection from="J3_J2" to="J2_J1" fromLane="1" toLane="1" via=":J2_5_1" tl="J2" linkIndex="6" dir="s" state="O"/>
    <connection from="J3_J2" to="J2_S2" fromLane="1" toLane="0" via=":J2_7_0" tl="J2" linkIndex="7" dir="l" state="o"/>
    <connection from="J3_J2" to="J2_J3" fromLane="1" toLane="1" via=":J2_8_0" tl="J2" linkIndex="8" dir="t" state="o"/>
    <connection from="J3_N3" to="N3_J3" fromLane="0" toLane="0" via=":N3_0_0" dir="t" state="M"/>
    <connection from="J3_S3" to="S3_J3" fromLane="0" toLane="0" via=":S3_0_0" dir="t" state="M"/>
    <connection from="N1_J1" to="J1_W" fromLane="0" toLane="0" via=":J1_0_0" tl="J1" linkIndex="0" dir="r" state="o"/>
    <connection from="N1_J1" to="J1_S1" fromLane="0" toLane="0" via=":J1_1_0" tl="J1" linkIndex="1" dir="s" state="o"/>
    <connection from="N1_J1" to="J1_J2" fromLane="0" toLane="1" via=":J1_2_0" tl="J1" linkIndex="2" dir="l" state="o"/>
    <connection from="N1_J1" to="J1_N1" fromLane="0" toLane="0" via=":J1_3_0" tl="J1" linkIndex="3" dir="t" state="o"/>
    <connection from="N2_J2" to="J2_J1" fromLane="0" toLane="0" via=":J2_0_0" tl="J2" linkIndex="0" dir="r" state="o"/>
    <connection from="N2_J2" to="J2_S2" fromLane="0" toLane="0" via=":J2_1_0" tl="J2" linkIndex="1" dir="s" state="o"/>
    <connection from="N2_J2" to="J2_J3" fromLane="0" toLane="1" via=":J2_2_0" tl="J2" linkIndex="2" dir="l" state="o"/>
    <connection from="N2_J2" to="J2_N2" fromLane="0" toLane="0" via=":J2_3_0" tl="J2" linkIndex="3" dir="t" state="o"/>
    <connection from="N3_J3" to="J3_J2" fromLane="0" toLane="0" via=":J3_0_0" tl="J3" linkIndex="0" dir="r" state="o"/>
    <connection from="N3_J3" to="J3_S3" fromLane="0" toLane="0" via=":J3_1_0" tl="J3" linkIndex="1" dir="s" state="o"/>
    <connection from="N3_J3" to="J3_E" fromLane="0" toLane="1" via=":J3_2_0" tl="J3" linkIndex="2" dir="l" state="o"/>
    <connection from="N3_J3" to="J3_N3" fromLane="0" toLane="0" via=":J3_3_0" tl="J3" linkIndex="3" dir="t" state="o"/>
    <connection from="S1_J1" to="J1_J2" fromLane="0" toLane="0" via=":J1_9_0" tl="J1" linkIndex="9" dir="r" state="o"/>
    <connection from="S1_J1" to="J1_N1" fromLane="0" toLane="0" via=":J1_10_0" tl="J1" linkIndex="10" dir="s" state="o"/>
    <connection from="S1_J1" to="J1_W" fromLane="0" toLane="1" via=":J1_11_0" tl="J1" linkIndex="11" dir="l" state="o"/>
    <connection from="S1_J1" to="J1_S1" fromLane="0" toLane="0" via=":J1_12_0" tl="J1" linkIndex="12" dir="t" state="o"/>
    <connection from="S2_J2" to="J2_J3" fromLane="0" toLane="0" via=":J2_9_0" tl="J2" linkIndex="9" dir="r" state="o"/>
    <connection from="S2_J2" to="J2_N2" fromLane="0" toLane="0" via=":J2_10_0" tl="J2" linkIndex="10" dir="s" state="o"/>
    <connection from="S2_J2" to="J2_J1" fromLane="0" toLane="1" via=":J2_11_0" tl="J2" linkIndex="11" dir="l" state="o"/>
    <connection from="S2_J2" to="J2_S2" fromLane="0" toLane="0" via=":J2_12_0" tl="J2" linkIndex="12" dir="t" state="o"/>
    <connection from="S3_J3" to="J3_E" fromLane="0" toLane="0" via=":J3_9_0" tl="J3" linkIndex="9" dir="r" state="o"/>
    <connection from="S3_J3" to="J3_N3" fromLane="0" toLane="0" via=":J3_10_0" tl="J3" linkIndex="10" dir="s" state="o"/>
    <connection from="S3_J3" to="J3_J2" fromLane="0" toLane="1" via=":J3_11_0" tl="J3" linkIndex="11" dir="l" state="o"/>
    <connection from="S3_J3" to="J3_S3" fromLane="0" toLane="0" via=":J3_12_0" tl="J3" linkIndex="12" dir="t" state="o"/>
    <connection from="W_J1" to="J1_S1" fromLane="0" toLane="0" via=":J1_13_0" tl="J1" linkIndex="13" dir="r" state="O"/>
    <connection from="W_J1" to="J1_J2" fromLane="0" toLane="0" via=":J1_14_0" tl="J1" linkIndex="14" dir="s" state="O"/>
    <connection from="W_J1" to="J1_J2" fromLane="1" toLane="1" via=":J1_14_1" tl="J1" linkIndex="15" dir="s" state="O"/>
    <connection from="W_J1" to="J1_N1" fromLane="1" toLane="0" via=":J1_16_0" tl="J1" linkIndex="16" dir="l" state="o"/>
    <connection from="W_J1" to="J1_W" fromLane="1" toLane="1" via=":J1_17_0" tl="J1" linkIndex="17" dir="t" state="o"/>

    <connection from=":E_0" to="E_J3" fromLane="0" toLane="1" dir="t" state="M"/>
    <connection from=":J1_0" to="J1_W" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J1_1" to="J1_S1" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J1_2" to="J1_J2" fromLane="0" toLane="1" via=":J1_18_0" dir="l" state="m"/>
    <connection from=":J1_18" to="J1_J2" fromLane="0" toLane="1" dir="l" state="M"/>
    <connection from=":J1_3" to="J1_N1" fromLane="0" toLane="0" via=":J1_19_0" dir="t" state="m"/>
    <connection from=":J1_19" to="J1_N1" fromLane="0" toLane="0" dir="t" state="M"/>
    <connection from=":J1_4" to="J1_N1" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J1_5" to="J1_W" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J1_5" to="J1_W" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":J1_7" to="J1_S1" fromLane="0" toLane="0" via=":J1_20_0" dir="l" state="m"/>
    <connection from=":J1_20" to="J1_S1" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":J1_8" to="J1_J2" fromLane="0" toLane="1" via=":J1_21_0" dir="t" state="m"/>
    <connection from=":J1_21" to="J1_J2" fromLane="0" toLane="1" dir="t" state="M"/>
    <connection from=":J1_9" to="J1_J2" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J1_10" to="J1_N1" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J1_11" to="J1_W" fromLane="0" toLane="1" via=":J1_22_0" dir="l" state="m"/>
    <connection from=":J1_22" to="J1_W" fromLane="0" toLane="1" dir="l" state="M"/>
    <connection from=":J1_12" to="J1_S1" fromLane="0" toLane="0" via=":J1_23_0" dir="t" state="m"/>
    <connection from=":J1_23" to="J1_S1" fromLane="0" toLane="0" dir="t" state="M"/>
    <connection from=":J1_13" to="J1_S1" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J1_14" to="J1_J2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J1_14" to="J1_J2" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":J1_16" to="J1_N1" fromLane="0" toLane="0" via=":J1_24_0" dir="l" state="m"/>
    <connection from=":J1_24" to="J1_N1" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":J1_17" to="J1_W" fromLane="0" toLane="1" via=":J1_25_0" dir="t" state="m"/>
    <connection from=":J1_25" to="J1_W" fromLane="0" toLane="1" dir="t" state="M"/>
    <connection from=":J2_0" to="J2_J1" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J2_1" to="J2_S2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J2_2" to="J2_J3" fromLane="0" toLane="1" via=":J2_18_0" dir="l" state="m"/>
    <connection from=":J2_18" to="J2_J3" fromLane="0" toLane="1" dir="l" state="M"/>
    <connection from=":J2_3" to="J2_N2" fromLane="0" toLane="0" via=":J2_19_0" dir="t" state="m"/>
    <connection from=":J2_19" to="J2_N2" fromLane="0" toLane="0" dir="t" state="M"/>
    <connection from=":J2_4" to="J2_N2" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J2_5" to="J2_J1" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J2_5" to="J2_J1" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":J2_7" to="J2_S2" fromLane="0" toLane="0" via=":J2_20_0" dir="l" state="m"/>
    <connection from=":J2_20" to="J2_S2" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":J2_8" to="J2_J3" fromLane="0" toLane="1" via=":J2_21_0" dir="t" state="m"/>
    <connection from=":J2_21" to="J2_J3" fromLane="0" toLane="1" dir="t" state="M"/>
    <connection from=":J2_9" to="J2_J3" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J2_10" to="J2_N2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J2_11" to="J2_J1" fromLane="0" toLane="1" via=":J2_22_0" dir="l" state="m"/>
    <connection from=":J2_22" to="J2_J1" fromLane="0" toLane="1" dir="l" state="M"/>
    <connection from=":J2_12" to="J2_S2" fromLane="0" toLane="0" via=":J2_23_0" dir="t" state="m"/>
    <connection from=":J2_23" to="J2_S2" fromLane="0" toLane="0" dir="t" state="M"/>
    <connection from=":J2_13" to="J2_S2" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J2_14" to="J2_J3" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J2_14" to="J2_J3" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":J2_16" to="J2_N2" fromLane="0" toLane="0" via=":J2_24_0" dir="l" state="m"/>
    <connection from=":J2_24" to="J2_N2" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":J2_17" to="J2_J1" fromLane="0" toLane="1" via=":J2_25_0" dir="t" state="m"/>
    <connection from=":J2_25" to="J2_J1" fromLane="0" toLane="1" dir="t" state="M"/>
    <connection from=":J3_0" to="J3_J2" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J3_1" to="J3_S3" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J3_2" to="J3_E" fromLane="0" toLane="1" via=":J3_18_0" dir="l" state="m"/>
    <connection from=":J3_18" to="J3_E" fromLane="0" toLane="1" dir="l" state="M"/>
    <connection from=":J3_3" to="J3_N3" fromLane="0" toLane="0" via=":J3_19_0" dir="t" state="m"/>
    <connection from=":J3_19" to="J3_N3" fromLane="0" toLane="0" dir="t" state="M"/>
    <connection from=":J3_4" to="J3_N3" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J3_5" to="J3_J2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J3_5" to="J3_J2" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":J3_7" to="J3_S3" fromLane="0" toLane="0" via=":J3_20_0" dir="l" state="m"/>
    <connection from=":J3_20" to="J3_S3" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":J3_8" to="J3_E" fromLane="0" toLane="1" via=":J3_21_0" dir="t" state="m"/>
    <connection from=":J3_21" to="J3_E" fromLane="0" toLane="1" dir="t" state="M"/>
    <connection from=":J3_9" to="J3_E" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J3_10" to="J3_N3" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J3_11" to="J3_J2" fromLane="0" toLane="1" via=":J3_22_0" dir="l" state="m"/>
    <connection from=":J3_22" to="J3_J2" fromLane="0" toLane="1" dir="l" state="M"/>
    <connection from=":J3_12" to="J3_S3" fromLane="0" toLane="0" via=":J3_23_0" dir="t" state="m"/>
    <connection from=":J3_23" to="J3_S3" fromLane="0" toLane="0" dir="t" state="M"/>
    <connection from=":J3_13" to="J3_S3" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J3_14" to="J3_E" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J3_14" to="J3_E" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":J3_16" to="J3_N3" fromLane="0" toLane="0" via=":J3_24_0" dir="l" state="m"/>
    <connection from=":J3_24" to="J3_N3" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":J3_17" to="J3_J2" fromLane="0" toLane="1" via=":J3_25_0" dir="t" state="m"/>
    <connection from=":J3_25" to="J3_J2" fromLane="0" toLane="1" dir="t" state="M"/>
    <connection from=":N1_0" to="N1_J1" fromLane="0" toLane="0" dir="t" state="M"/>
    <connection from=":N2_0" to="N2_J2" fromLane="0" toLane="0" dir="t" state="M"/>
    <connection from=":N3_0" to="N3_J3" fromLane="0" toLane="0" dir="t" state="M"/>
    <connection from=":S1_0" to="S1_J1" fromLane="0" toLane="0" dir="t" state="M"/>
    <connection from=":S2_0" to="S2_J2" fromLane="0" toLane="0" dir="t" state="M"/>
    <connection from=":S3_0" to="S3_J3" fromLane="0" toLane="0" dir="t" state="M"/>
    <connection from=":W_0" to="W_J1" fromLane="0" toLane="1" dir="t" state="M"/>

</net>
