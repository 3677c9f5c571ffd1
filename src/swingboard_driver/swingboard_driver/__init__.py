"""CANopen CiA 402 servo driver of the swingboard bed, with an emulated drive and a simulated plant."""
