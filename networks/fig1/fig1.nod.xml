<?xml version="1.0" encoding="UTF-8"?>
<nodes>
    <node id="n-1_0" x="-100.00" y="0.00"/>
    <node id="n-1_1" x="0.00" y="0.00"/>
    <node id="n-1_2" x="100.00" y="0.00"/>
    <node id="n-1_3" x="200.00" y="0.00"/>
    <node id="n0_-1" x="-200.00" y="100.00"/>
    <node id="n0_0" x="-100.00" y="100.00" type="traffic_light"/>
    <node id="n0_1" x="0.00" y="100.00" type="traffic_light"/>
    <node id="n0_2" x="100.00" y="100.00" type="traffic_light"/>
    <node id="n0_3" x="200.00" y="100.00" type="traffic_light"/>
    <node id="n0_4" x="300.00" y="100.00"/>
    <node id="n1_-1" x="-200.00" y="200.00"/>
    <node id="n1_0" x="-100.00" y="200.00" type="traffic_light"/>
    <node id="n1_1" x="0.00" y="200.00" type="traffic_light"/>
    <node id="n1_2" x="100.00" y="200.00" type="traffic_light"/>
    <node id="n1_3" x="200.00" y="200.00" type="traffic_light"/>
    <node id="n1_4" x="300.00" y="200.00"/>
    <node id="n2_-1" x="-200.00" y="300.00"/>
    <node id="n2_0" x="-100.00" y="300.00" type="traffic_light"/>
    <node id="n2_1" x="0.00" y="300.00" type="traffic_light"/>
    <node id="n2_2" x="100.00" y="300.00" type="traffic_light"/>
    <node id="n2_3" x="200.00" y="300.00" type="traffic_light"/>
    <node id="n2_4" x="300.00" y="300.00"/>
    <node id="n3_-1" x="-200.00" y="400.00"/>
    <node id="n3_0" x="-100.00" y="400.00" type="traffic_light"/>
    <node id="n3_1" x="0.00" y="400.00" type="traffic_light"/>
    <node id="n3_2" x="100.00" y="400.00" type="traffic_light"/>
    <node id="n3_3" x="200.00" y="400.00" type="traffic_light"/>
    <node id="n3_4" x="300.00" y="400.00"/>
    <node id="n4_0" x="-100.00" y="500.00"/>
    <node id="n4_1" x="0.00" y="500.00"/>
    <node id="n4_2" x="100.00" y="500.00"/>
    <node id="n4_3" x="200.00" y="500.00"/>
</nodes>
