<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="twolink_plant" guid="{8b5c7d9f-289c-4d85-3649-5b4956f5676e}" description="Nonlinear planar two-link robot arm (Euler-Lagrange, Table 1 of the paper), fixed-step DOP853 (or RK4) under zero-order-hold joint torques" version="0.1.0" generationTool="twolink 0.1.0" variableNamingConvention="flat" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="twolink_plant" needsExecutionTool="false" completedIntegratorStepNotNeeded="true" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
  <CoSimulation modelIdentifier="twolink_plant" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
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
    <!-- index 1 -->
    <ScalarVariable name="tau1" valueReference="1" description="Joint 1 (shoulder) torque, held constant over a communication step" causality="input" variability="continuous">
      <Real unit="N.m" start="0.0"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="tau2" valueReference="2" description="Joint 2 (elbow) torque, held constant over a communication step" causality="input" variability="continuous">
      <Real unit="N.m" start="0.0"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="q1" valueReference="3" description="Joint 1 angle from the horizontal axis (y up)" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="q2" valueReference="4" description="Joint 2 angle relative to link 1" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="dq1" valueReference="5" description="Joint 1 angular velocity" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="dq2" valueReference="6" description="Joint 2 angular velocity" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="x_tip" valueReference="7" description="End-effector x position (tip of link 2, length l2)" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="y_tip" valueReference="8" description="End-effector y position (tip of link 2, length l2)" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="m1" valueReference="10" description="Mass of link 1" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg" start="50.0"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="m2" valueReference="11" description="Mass of link 2" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg" start="150.0"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="l1" valueReference="12" description="Length of link 1" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="1.0"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="lc1" valueReference="13" description="Joint 1 to centre of mass of link 1 (&lt;= l1)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0.5"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="lc2" valueReference="14" description="Joint 2 to centre of mass of link 2 (&lt;= l2)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0.8"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="I1" valueReference="15" description="Moment of inertia of link 1 about its centre of mass" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg.m2" start="5.0"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="I2" valueReference="16" description="Moment of inertia of link 2 about its centre of mass" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg.m2" start="50.0"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="g" valueReference="17" description="Gravitational acceleration (along -y)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s2" start="9.81"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="b1" valueReference="18" description="Viscous damping of joint 1 (default: the geared joint the MPC FMU&apos;s model was identified on)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.m.s/rad" start="200.0"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="b2" valueReference="19" description="Viscous damping of joint 2 (default: the geared joint the MPC FMU&apos;s model was identified on)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.m.s/rad" start="100.0"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="l2" valueReference="20" description="Length of link 2 (tip position only; not in the paper&apos;s Table 1)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="1.0"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="q1_0" valueReference="21" description="Initial joint 1 angle (default: link 1 hanging)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad" start="-1.5707963267948966"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="q2_0" valueReference="22" description="Initial joint 2 angle (default: link 2 0.3 rad below horizontal, the paper&apos;s set-point task)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad" start="1.2707963267948965"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="dq1_0" valueReference="23" description="Initial joint 1 angular velocity" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="dq2_0" valueReference="24" description="Initial joint 2 angular velocity" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="max_substep" valueReference="25" description="Largest internal integration step (Co-Simulation); each communication step is split into equal substeps. 0: the method&apos;s default (DOP853 0.01 s, RK4 2.5e-4 s)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="s" min="0.0" max="1.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="integrator" valueReference="26" description="Co-Simulation integration method: 1 = DOP853 (8th order, fixed step), 0 = classical RK4" causality="parameter" variability="fixed" initial="exact">
      <Integer min="0" max="1" start="1"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="der(q1)" valueReference="30" description="Time derivative of q1 (= dq1)" causality="local" variability="continuous" initial="calculated">
      <Real unit="rad/s" derivative="3"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="der(q2)" valueReference="31" description="Time derivative of q2 (= dq2)" causality="local" variability="continuous" initial="calculated">
      <Real unit="rad/s" derivative="4"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="der(dq1)" valueReference="32" description="Joint 1 angular acceleration from the equations of motion" causality="local" variability="continuous" initial="calculated">
      <Real unit="rad/s2" derivative="5"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="der(dq2)" valueReference="33" description="Joint 2 angular acceleration from the equations of motion" causality="local" variability="continuous" initial="calculated">
      <Real unit="rad/s2" derivative="6"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3" dependencies=""/>
      <Unknown index="4" dependencies=""/>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
      <Unknown index="7" dependencies=""/>
      <Unknown index="8" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="26"/>
      <Unknown index="27"/>
      <Unknown index="28"/>
      <Unknown index="29"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="3" dependencies="20"/>
      <Unknown index="4" dependencies="21"/>
      <Unknown index="5" dependencies="22"/>
      <Unknown index="6" dependencies="23"/>
      <Unknown index="7" dependencies="11 19 20 21"/>
      <Unknown index="8" dependencies="11 19 20 21"/>
      <Unknown index="26" dependencies="22"/>
      <Unknown index="27" dependencies="23"/>
      <Unknown index="28" dependencies="1 2 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25"/>
      <Unknown index="29" dependencies="1 2 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
