<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="twolink_plant" instantiationToken="{44fa91c9-1bfc-c69e-99cf-64614f22dd02}" description="Nonlinear planar two-link robot arm (Euler-Lagrange, Table 1 of the paper), fixed-step DOP853 (or RK4) under zero-order-hold joint torques" version="0.1.0" generationTool="twolink 0.1.0" variableNamingConvention="flat">
  <ModelExchange modelIdentifier="twolink_plant" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" needsCompletedIntegratorStep="false"/>
  <CoSimulation modelIdentifier="twolink_plant" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>
  <UnitDefinitions>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
    <Unit name="m">
      <BaseUnit m="1"/>
    </Unit>
    <Unit name="kg">
      <BaseUnit kg="1"/>
    </Unit>
    <Unit name="kg.m2">
      <BaseUnit kg="1" m="2"/>
    </Unit>
    <Unit name="m/s2">
      <BaseUnit m="1" s="-2"/>
    </Unit>
    <Unit name="rad">
      <BaseUnit rad="1"/>
    </Unit>
    <Unit name="rad/s">
      <BaseUnit s="-1" rad="1"/>
    </Unit>
    <Unit name="rad/s2">
      <BaseUnit s="-2" rad="1"/>
    </Unit>
    <Unit name="N.m">
      <BaseUnit kg="1" m="2" s="-2"/>
    </Unit>
    <Unit name="N.m.s/rad">
      <BaseUnit kg="1" m="2" s="-1" rad="-1"/>
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="Errors: illegal calls, bad arguments, failed steps"/>
    <Category name="logStatusWarning" description="Warnings: recoverable problems (e.g. a QP that did not converge)"/>
    <Category name="logEvents" description="Debug messages: initialisation, resets, state handling"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="10.0" tolerance="1e-8" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" description="Simulation time"/>
    <Float64 name="tau" valueReference="1" description="[tau1] Joint 1 (shoulder) torque, held constant over a communication step; [tau2] Joint 2 (elbow) torque, held constant over a communication step" causality="input" variability="continuous" unit="N.m" start="0.0 0.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="q" valueReference="3" description="[q1] Joint 1 angle from the horizontal axis (y up); [q2] Joint 2 angle relative to link 1" causality="output" variability="continuous" initial="calculated" unit="rad">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="dq" valueReference="5" description="[dq1] Joint 1 angular velocity; [dq2] Joint 2 angular velocity" causality="output" variability="continuous" initial="calculated" unit="rad/s">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="x_tip" valueReference="7" description="End-effector x position (tip of link 2, length l2)" causality="output" variability="continuous" initial="calculated" unit="m"/>
    <Float64 name="y_tip" valueReference="8" description="End-effector y position (tip of link 2, length l2)" causality="output" variability="continuous" initial="calculated" unit="m"/>
    <Float64 name="m1" valueReference="10" description="Mass of link 1" causality="parameter" variability="fixed" initial="exact" unit="kg" start="50.0"/>
    <Float64 name="m2" valueReference="11" description="Mass of link 2" causality="parameter" variability="fixed" initial="exact" unit="kg" start="150.0"/>
    <Float64 name="l1" valueReference="12" description="Length of link 1" causality="parameter" variability="fixed" initial="exact" unit="m" start="1.0"/>
    <Float64 name="lc1" valueReference="13" description="Joint 1 to centre of mass of link 1 (&lt;= l1)" causality="parameter" variability="fixed" initial="exact" unit="m" start="0.5"/>
    <Float64 name="lc2" valueReference="14" description="Joint 2 to centre of mass of link 2 (&lt;= l2)" causality="parameter" variability="fixed" initial="exact" unit="m" start="0.8"/>
    <Float64 name="I1" valueReference="15" description="Moment of inertia of link 1 about its centre of mass" causality="parameter" variability="fixed" initial="exact" unit="kg.m2" start="5.0"/>
    <Float64 name="I2" valueReference="16" description="Moment of inertia of link 2 about its centre of mass" causality="parameter" variability="fixed" initial="exact" unit="kg.m2" start="50.0"/>
    <Float64 name="g" valueReference="17" description="Gravitational acceleration (along -y)" causality="parameter" variability="fixed" initial="exact" unit="m/s2" start="9.81"/>
    <Float64 name="b1" valueReference="18" description="Viscous damping of joint 1 (default: the geared joint the MPC FMU&apos;s model was identified on)" causality="parameter" variability="fixed" initial="exact" unit="N.m.s/rad" start="200.0"/>
    <Float64 name="b2" valueReference="19" description="Viscous damping of joint 2 (default: the geared joint the MPC FMU&apos;s model was identified on)" causality="parameter" variability="fixed" initial="exact" unit="N.m.s/rad" start="100.0"/>
    <Float64 name="l2" valueReference="20" description="Length of link 2 (tip position only; not in the paper&apos;s Table 1)" causality="parameter" variability="fixed" initial="exact" unit="m" start="1.0"/>
    <Float64 name="q1_0" valueReference="21" description="Initial joint 1 angle (default: link 1 hanging)" causality="parameter" variability="fixed" initial="exact" unit="rad" start="-1.5707963267948966"/>
    <Float64 name="q2_0" valueReference="22" description="Initial joint 2 angle (default: link 2 0.3 rad below horizontal, the paper&apos;s set-point task)" causality="parameter" variability="fixed" initial="exact" unit="rad" start="1.2707963267948965"/>
    <Float64 name="dq1_0" valueReference="23" description="Initial joint 1 angular velocity" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="0.0"/>
    <Float64 name="dq2_0" valueReference="24" description="Initial joint 2 angular velocity" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="0.0"/>
    <Float64 name="max_substep" valueReference="25" description="Largest internal integration step (Co-Simulation); each communication step is split into equal substeps. 0: the method&apos;s default (DOP853 0.01 s, RK4 2.5e-4 s)" causality="parameter" variability="fixed" initial="exact" unit="s" min="0.0" max="1.0" start="0.0"/>
    <Int32 name="integrator" valueReference="26" description="Co-Simulation integration method: 1 = DOP853 (8th order, fixed step), 0 = classical RK4" causality="parameter" variability="fixed" initial="exact" min="0" max="1" start="1"/>
    <Float64 name="der(q)" valueReference="30" description="[der(q1)] Time derivative of q1 (= dq1); [der(q2)] Time derivative of q2 (= dq2)" causality="local" variability="continuous" initial="calculated" unit="rad/s" derivative="3">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="der(dq)" valueReference="32" description="[der(dq1)] Joint 1 angular acceleration from the equations of motion; [der(dq2)] Joint 2 angular acceleration from the equations of motion" causality="local" variability="continuous" initial="calculated" unit="rad/s2" derivative="5">
      <Dimension start="2"/>
    </Float64>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="3" dependencies=""/>
    <Output valueReference="5" dependencies=""/>
    <Output valueReference="7" dependencies=""/>
    <Output valueReference="8" dependencies=""/>
    <ContinuousStateDerivative valueReference="30"/>
    <ContinuousStateDerivative valueReference="32"/>
    <InitialUnknown valueReference="3" dependencies="21 22"/>
    <InitialUnknown valueReference="5" dependencies="23 24"/>
    <InitialUnknown valueReference="7" dependencies="12 20 21 22"/>
    <InitialUnknown valueReference="8" dependencies="12 20 21 22"/>
    <InitialUnknown valueReference="30" dependencies="23 24"/>
    <InitialUnknown valueReference="32" dependencies="1 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26"/>
  </ModelStructure>
</fmiModelDescription>
