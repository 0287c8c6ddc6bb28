<?xml version="1.0" encoding="UTF-8"?>
<!-- The mock model of tests/native/cs_model.h, written by hand: value references and
     variabilities as in CS_REALS and CS_BOOLEANS there. -->
<fmiModelDescription fmiVersion="2.0" modelName="mock2dof" guid="{7a3c2e10-mock-4dof-8a1e-cablestation0}"
  description="A damped two-mass oscillator with a cut input, to test the CableStation FMI layer"
  generationTool="tests/native (by hand)" variableNamingConvention="structured" numberOfEventIndicators="1">
  <ModelExchange modelIdentifier="CableStation" canGetAndSetFMUstate="true" canSerializeFMUstate="true"
    completedIntegratorStepNotNeeded="true" canNotUseMemoryManagementFunctions="true"/>
  <CoSimulation modelIdentifier="CableStation" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true" needsExecutionTool="false"
    canInterpolateInputs="false" maxOutputDerivativeOrder="0" canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="kg"/>
    <Unit name="N/m"/>
    <Unit name="N.s/m"/>
    <Unit name="m"/>
    <Unit name="s"/>
    <Unit name="N"/>
    <Unit name="rad/s"/>
    <Unit name="m/s"/>
    <Unit name="J"/>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusWarning"/>
    <Category name="logStatusDiscard"/>
    <Category name="logStatusError"/>
    <Category name="logStatusFatal"/>
    <Category name="logAll"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="10" tolerance="1e-10" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="m1" valueReference="0" causality="parameter" variability="fixed" initial="exact"><Real start="1.0" unit="kg"/></ScalarVariable>
    <ScalarVariable name="m2" valueReference="1" causality="parameter" variability="fixed" initial="exact"><Real start="0.5" unit="kg"/></ScalarVariable>
    <ScalarVariable name="k1" valueReference="2" causality="parameter" variability="fixed" initial="exact"><Real start="4.0" unit="N/m"/></ScalarVariable>
    <ScalarVariable name="k2" valueReference="3" causality="parameter" variability="fixed" initial="exact"><Real start="2.0" unit="N/m"/></ScalarVariable>
    <ScalarVariable name="c1" valueReference="4" causality="parameter" variability="fixed" initial="exact"><Real start="0.1" unit="N.s/m"/></ScalarVariable>
    <ScalarVariable name="c2" valueReference="5" causality="parameter" variability="tunable" initial="exact"><Real start="0.05" unit="N.s/m"/></ScalarVariable>
    <ScalarVariable name="x1_0" valueReference="6" causality="parameter" variability="fixed" initial="exact"><Real start="1.0" unit="m"/></ScalarVariable>
    <ScalarVariable name="x2_0" valueReference="7" causality="parameter" variability="fixed" initial="exact"><Real start="-0.5" unit="m"/></ScalarVariable>
    <ScalarVariable name="max_step" valueReference="8" causality="parameter" variability="tunable" initial="exact"><Real start="100.0" unit="s"/></ScalarVariable>
    <ScalarVariable name="mock_fault" valueReference="9" causality="parameter" variability="fixed" initial="exact"><Real start="0.0"/></ScalarVariable>
    <ScalarVariable name="force" valueReference="10" causality="input" variability="continuous"><Real start="0.0" unit="N"/></ScalarVariable>
    <ScalarVariable name="omega1" valueReference="11" causality="calculatedParameter" variability="fixed" initial="calculated"><Real unit="rad/s"/></ScalarVariable>
    <ScalarVariable name="x1" valueReference="12" causality="output" variability="continuous" initial="calculated"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="x2" valueReference="13" causality="output" variability="continuous" initial="calculated"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="v1" valueReference="14" causality="output" variability="continuous" initial="calculated"><Real unit="m/s" nominal="2.0"/></ScalarVariable>
    <ScalarVariable name="v2" valueReference="15" causality="output" variability="continuous" initial="calculated"><Real unit="m/s" nominal="2.0"/></ScalarVariable>
    <ScalarVariable name="der(x1)" valueReference="16" causality="local" variability="continuous" initial="calculated"><Real derivative="13"/></ScalarVariable>
    <ScalarVariable name="der(x2)" valueReference="17" causality="local" variability="continuous" initial="calculated"><Real derivative="14"/></ScalarVariable>
    <ScalarVariable name="der(v1)" valueReference="18" causality="local" variability="continuous" initial="calculated"><Real derivative="15"/></ScalarVariable>
    <ScalarVariable name="der(v2)" valueReference="19" causality="local" variability="continuous" initial="calculated"><Real derivative="16"/></ScalarVariable>
    <ScalarVariable name="energy" valueReference="20" causality="output" variability="continuous" initial="calculated"><Real unit="J"/></ScalarVariable>
    <ScalarVariable name="cut" valueReference="0" causality="input" variability="discrete"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="is_cut" valueReference="1" causality="output" variability="discrete" initial="calculated"><Boolean/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="13"/>
      <Unknown index="14"/>
      <Unknown index="15"/>
      <Unknown index="16"/>
      <Unknown index="21"/>
      <Unknown index="23"/>
    </Outputs>
    <Derivatives>
      <Unknown index="17"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="12"/>
      <Unknown index="13"/>
      <Unknown index="14"/>
      <Unknown index="15"/>
      <Unknown index="16"/>
      <Unknown index="17"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="23"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
