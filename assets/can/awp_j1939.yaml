# CAN mapping of the awp24 machine: J1939 with our proprietary PGNs (assets/can/awp.dbc).
# Quantities: SI = scale * DBC value + offset (docs/interfaces.md, "CAN mapping").
can:
  description: J1939, proprietary valve command (PGN 0xEF00), SI units on the bus
  dbc: [awp.dbc]
  bitrate_bps: 250000
  filter_foreign: false            # true: python-can can_filters keep other nodes' frames out (uncounted)
  addresses: {ecu: 0x27, valve: 0x80, boom: 0x90, basket: 0x91, joystick: 0x93}
  messages:                        # who sends each message; E2E signals (link/e2e.py), if any
    ValveCommand:     {source: ecu, counter: AliveCounter, crc: Crc}
    ValveStatusSlew:  {source: valve, counter: AliveCounter, crc: Crc}
    ValveStatusLift:  {source: valve, counter: AliveCounter, crc: Crc}
    ValveStatusTele:  {source: valve, counter: AliveCounter, crc: Crc}
    ValveStatusYaw:   {source: valve, counter: AliveCounter, crc: Crc}
    BoomSensors:      {source: boom, counter: AliveCounter, crc: Crc}
    BasketSensors:    {source: basket, counter: AliveCounter, crc: Crc}
    TipAccel:         {source: basket, counter: AliveCounter, crc: Crc}
    EcuStatus:        {source: ecu, counter: AliveCounter, crc: Crc}
    BasketJoystick:   {source: joystick, counter: AliveCounter, crc: Crc}
    DM1:              {source: ecu, counter: AliveCounter}
  quantities:
    demand.slew:       {message: ValveCommand, signal: SlewFlowDemand}   # m3/s
    demand.lift:       {message: ValveCommand, signal: LiftFlowDemand}
    demand.tele:       {message: ValveCommand, signal: TeleFlowDemand}
    demand.yaw:        {message: ValveCommand, signal: YawFlowDemand}
    demand.mode:       {message: ValveCommand, signal: ValveMode}
    status.slew.flow:       {message: ValveStatusSlew, signal: Flow}
    status.slew.pressure_a: {message: ValveStatusSlew, signal: PressureA}
    status.slew.pressure_b: {message: ValveStatusSlew, signal: PressureB}
    status.slew.fault:      {message: ValveStatusSlew, signal: Fault}
    status.slew.state:      {message: ValveStatusSlew, signal: ValveState}
    status.lift.flow:       {message: ValveStatusLift, signal: Flow}
    status.lift.pressure_a: {message: ValveStatusLift, signal: PressureA}
    status.lift.pressure_b: {message: ValveStatusLift, signal: PressureB}
    status.lift.fault:      {message: ValveStatusLift, signal: Fault}
    status.lift.state:      {message: ValveStatusLift, signal: ValveState}
    status.tele.flow:       {message: ValveStatusTele, signal: Flow}
    status.tele.pressure_a: {message: ValveStatusTele, signal: PressureA}
    status.tele.pressure_b: {message: ValveStatusTele, signal: PressureB}
    status.tele.fault:      {message: ValveStatusTele, signal: Fault}
    status.tele.state:      {message: ValveStatusTele, signal: ValveState}
    status.yaw.flow:       {message: ValveStatusYaw, signal: Flow}
    status.yaw.pressure_a: {message: ValveStatusYaw, signal: PressureA}
    status.yaw.pressure_b: {message: ValveStatusYaw, signal: PressureB}
    status.yaw.fault:      {message: ValveStatusYaw, signal: Fault}
    status.yaw.state:      {message: ValveStatusYaw, signal: ValveState}
    sensor.theta1:      {message: BoomSensors, signal: Theta1}
    sensor.l_ab:        {message: BoomSensors, signal: LiftCylinderLength}
    sensor.tele_stroke: {message: BoomSensors, signal: TeleStroke}
    sensor.boom_fault:  {message: BoomSensors, signal: SensorFault}
    sensor.theta5:      {message: BasketSensors, signal: Theta5}
    sensor.load:        {message: BasketSensors, signal: BasketLoad}     # kg; not available: no load cell
    sensor.basket_fault: {message: BasketSensors, signal: SensorFault}
    sensor.accel_x:     {message: TipAccel, signal: AccelX}
    sensor.accel_y:     {message: TipAccel, signal: AccelY}
    sensor.accel_z:     {message: TipAccel, signal: AccelZ}
    sensor.accel_fault: {message: TipAccel, signal: SensorFault}
    ecu.mode:           {message: EcuStatus, signal: EcuMode}
    ecu.alarms:         {message: EcuStatus, signal: AlarmBits}
    ecu.rx_errors:      {message: EcuStatus, signal: RxErrorCount}
    joystick.axis1:     {message: BasketJoystick, signal: Axis1}        # slew / x
    joystick.axis2:     {message: BasketJoystick, signal: Axis2}        # lift / y
    joystick.axis3:     {message: BasketJoystick, signal: Axis3}        # tele / z
    joystick.axis4:     {message: BasketJoystick, signal: Axis4}        # yaw / phi rate
    joystick.enable:    {message: BasketJoystick, signal: Enable}       # deadman
    joystick.estop:     {message: BasketJoystick, signal: EStop}
    joystick.mode:      {message: BasketJoystick, signal: ModeSelect}
